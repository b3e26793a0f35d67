"""The package as a user installs it: a wheel built from the sources, installed into a fresh
venv outside the checkout, with the checkout not importable. The editable install that `make`
builds reads every data file from the checkout, so only this catches a file the wheel leaves
out (the controller's gains, the vehicle file, the demo's default mission).

The fresh venv reuses the third-party packages of the test interpreter's venv through a
``.pth`` path line (a path line only, so the editable install's finder in that venv never
runs); what is imported from this project must come from the wheel, and the test says so.
"""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from conftest import scale

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("auv_core", "vehicle_sim", "controller_service", "ground_tools")
#: What the wheel is built from: the same set as docker/Dockerfile copies into its build stage.
SOURCES = ("pyproject.toml", "README.md", "LICENSE", "missions", *PACKAGES)
#: A short lockstep mission: 15 m north at 2 m depth, where scenario 2's vehicle starts.
SHORT_MISSION = """name = "Short leg"
frame = "local_ned"
speed_m_s = 1.0
waypoints = [
    { north_m = 0.0, east_m = 0.0, down_m = 2.0 },
    { north_m = 15.0, east_m = 0.0, down_m = 2.0 },
]
"""


def _run(cmd: list[str], *, cwd: Path, env: dict[str, str], timeout: float) -> str:
    """``cmd`` to its end (``timeout`` is a guard against a hang, scaled); its stdout."""
    res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                         stdin=subprocess.DEVNULL, timeout=scale(timeout))  # fmt: skip
    assert res.returncode == 0, (
        f"{cmd}: exit {res.returncode}\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    )
    return res.stdout


def _package_files(base: Path) -> set[str]:
    """Every file under the project's packages in ``base``, relative, caches left out."""
    out = set()
    for pkg in PACKAGES:
        for dirpath, dirnames, filenames in os.walk(base / pkg, followlinks=True):
            dirnames[:] = [d for d in dirnames if d != "__pycache__"]
            rel = Path(dirpath).relative_to(base)
            out.update(str(rel / f) for f in filenames if not f.endswith(".pyc"))
    return out


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, str]]:
    """A venv with the wheel installed, and the environment that runs it (no PYTHONPATH)."""
    top = tmp_path_factory.mktemp("wheel")
    src, dist, venv = top / "src", top / "dist", top / "venv"
    src.mkdir()
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, symlinks=True,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))  # fmt: skip
        else:
            shutil.copy2(ROOT / name, src / name)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--quiet"]
    _run([*pip, "wheel", "--no-deps", "--wheel-dir", str(dist), str(src)], cwd=top, env=env,
         timeout=300.0)  # fmt: skip
    (wheel,) = dist.glob("auv_stack-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert "auv_stack-0.1.0.dist-info/licenses/LICENSE" in names, sorted(names)[-10:]
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=top, env=env,
         timeout=120.0)  # fmt: skip
    py = venv / "bin" / "python"
    purelib = _run([str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                   cwd=top, env=env, timeout=60.0).strip()  # fmt: skip
    (Path(purelib) / "third_party.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    _run([*pip, "--python", str(py), "install", "--no-deps", "--no-index", str(wheel)],
         cwd=top, env=env, timeout=300.0)  # fmt: skip
    return venv, env


def test_the_wheel_carries_every_file_and_its_programs_run(
    installed: tuple[Path, dict[str, str]], tmp_path: Path
) -> None:
    venv, env = installed
    py = str(venv / "bin" / "python")
    where = _run([py, "-c", "import controller_service, ground_tools.demo as d; "
                  "print(controller_service.__file__); print(d.DEFAULT_MISSION)"],
                 cwd=tmp_path, env=env, timeout=120.0).split()  # fmt: skip
    module, default_mission = (Path(p) for p in where)
    assert module.is_relative_to(venv), f"imported from the checkout: {module}"
    site_dir = module.parents[1]
    missing = _package_files(ROOT) - _package_files(site_dir)
    assert not missing, f"left out of the wheel: {sorted(missing)}"
    assert default_mission.is_relative_to(venv) and default_mission.is_file(), default_mission
    for program in ("auv-sim", "auv-controller", "auv-ground"):
        text = _run([str(venv / "bin" / program), "--help"], cwd=tmp_path, env=env,
                    timeout=120.0)  # fmt: skip
        assert "usage:" in text, program
    text = _run([str(venv / "bin" / "auv-ground"), "demo", "--help"], cwd=tmp_path, env=env,
                timeout=120.0)  # fmt: skip
    assert "--mission" in text and "scenario2.toml" in text


@pytest.mark.slow  # about a minute: a fresh install compiles every numba kernel cold
def test_the_installed_programs_fly_a_short_mission(
    installed: tuple[Path, dict[str, str]], tmp_path: Path
) -> None:
    """``auv-ground demo`` from the venv: auv-sim and auv-controller as processes, the upload,
    arm and start through MAVLink, the mission to its end in lockstep, the metrics written."""
    venv, env = installed
    mission = tmp_path / "short.toml"
    mission.write_text(SHORT_MISSION)
    out = tmp_path / "out"
    text = _run([str(venv / "bin" / "auv-ground"), "demo", "--mission", str(mission), "--out",
                 str(out)], cwd=tmp_path, env=env, timeout=600.0)  # fmt: skip
    assert "arm: ACCEPTED" in text and "start: ACCEPTED" in text, text
    metrics = (out / "metrics.json").read_text()
    assert '"method": "aftfontsmc"' in metrics
    for name in ("truth.npz", "flight.npz", "demo.rrd", "truth.rrd"):
        assert (out / name).stat().st_size > 0, name
