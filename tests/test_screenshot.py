"""``auv-ground inspect --screenshot`` shows the data, not a viewer still loading it.

A recording the size of the demo's (a helix flown for 1000 s, every row kept) is written with
the controller's own tap and its blueprint, rendered headlessly by the viewer that ships with
the SDK, and the PNG is read back: the 3D view holds the travelled path and the reference, and
both time-series panels of the first tab (errors, disturbance) hold drawn curves, i.e. pixels
of the series' colours, where a viewer that has not loaded the chunks shows only the grey
background and "Loading...".
"""

from __future__ import annotations

import glob
from pathlib import Path

import numpy as np
import pytest
from conftest import auv_ground

from controller_service.controller import OUTPUT
from controller_service.telemetry import make_tap

WIDTH, HEIGHT = 1600, 900
#: The panels' rectangles as fractions of the window (x0, y0, x1, y1), from the blueprint
#: (controller_service.telemetry.blueprint): the 3D view over the events on the left half, the
#: tabs on the right half with "errors" over "disturbance"; under them the time panel. Each is
#: taken inside its panel, clear of the titles and the axis labels.
PANELS = {
    "3D": (0.02, 0.08, 0.48, 0.54),
    "errors": (0.53, 0.11, 0.99, 0.38),
    "disturbance": (0.53, 0.45, 0.99, 0.72),
}
#: The least share of a plot's area in series colours: the legend's dots alone are far less.
MIN_CURVE_SHARE = 0.01


def _vulkan() -> bool:
    return bool(glob.glob("/usr/share/vulkan/icd.d/*.json") or glob.glob("/etc/vulkan/icd.d/*"))


def _demo_sized_recording(path: Path) -> None:
    """1000 s at 100 rows per second, the helix of scenario 2 with small errors."""
    n, dt = 100_000, 0.01
    t = np.arange(n) * dt
    w = 0.01
    eta_d = np.zeros((n, 6))
    eta_d[:, 0], eta_d[:, 1], eta_d[:, 2] = 100 * np.sin(w * t), 100 * np.cos(w * t) - 95, 0.1 * t
    eta_d[:, 5] = np.arctan2(-np.sin(w * t), np.cos(w * t))
    rng = np.random.default_rng(1)
    eta = eta_d + 0.05 * np.sin(np.outer(t, np.arange(1, 7) * 0.05))
    nu = np.tile([1.0, 0.0, 0.1, 0.0, 0.0, -w], (n, 1))
    out = np.zeros((n, OUTPUT.size))
    tau_d = rng.uniform(-3.0, 3.0, (n, 6))
    tap = make_tap(f"save:{path}", runs=["aftfontsmc"], hz=100.0)
    tap.path("aftfontsmc", eta_d[::100, 0:3])
    block = 10_000  # the controller hands the tap blocks of rows, never one row at a time
    for a in range(0, n, block):
        s = slice(a, a + block)
        tap.rows("aftfontsmc", t[s], eta[s], eta_d[s], nu[s], out[s], tau_d[s])
    tap.close()


def _coloured_share(image: np.ndarray, box: tuple[float, float, float, float]) -> float:
    """The share of the pixels in ``box`` that are coloured (not grey: background, grid,
    text and the time cursor are all grey)."""
    h, w = image.shape[:2]
    x0, y0, x1, y1 = box
    part = image[round(y0 * h) : round(y1 * h), round(x0 * w) : round(x1 * w), :3]
    chroma = part.max(axis=2) - part.min(axis=2)
    return float(np.mean(chroma > 0.25))


@pytest.mark.skipif(not _vulkan(), reason="rendering needs a Vulkan driver: apt-get install "
                    "mesa-vulkan-drivers (.ci/run installs it on Debian)")  # fmt: skip
def test_the_screenshot_shows_the_loaded_recording(tmp_path: Path) -> None:
    import matplotlib.image

    rrd = tmp_path / "demo.rrd"
    _demo_sized_recording(rrd)
    png = tmp_path / "shot.png"
    res = auv_ground("inspect", str(rrd), "--screenshot", str(png), "--size",
                     f"{WIDTH}x{HEIGHT}", timeout=600.0)  # fmt: skip
    assert res.returncode == 0, res.stderr
    image = matplotlib.image.imread(png)
    h, w = image.shape[:2]
    assert h * WIDTH == w * HEIGHT, image.shape  # the window's shape, at any pixel density
    shares = {name: _coloured_share(image, box) for name, box in PANELS.items()}
    for name in ("errors", "disturbance"):
        assert shares[name] > MIN_CURVE_SHARE, (name, shares)
    # The travelled path (red) and the reference (green) are drawn in the 3D view.
    x0, y0, x1, y1 = PANELS["3D"]
    view = image[round(y0 * h) : round(y1 * h), round(x0 * w) : round(x1 * w), :3]
    red = (view[..., 0] > 0.6) & (view[..., 1] < 0.45) & (view[..., 2] < 0.4)
    green = (view[..., 1] > 0.55) & (view[..., 0] < 0.45) & (view[..., 2] < 0.5)
    assert red.sum() > 200 and green.sum() > 200, (int(red.sum()), int(green.sum()))
