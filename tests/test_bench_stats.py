"""The benchmarks' statistics and floors, and the start-up they measure.

Known truth: percentiles of samples whose percentiles are known; a real UDP ping-pong between
two processes; the import list of `auv-ground --help` (no numpy, numba, scipy, rerun); the
compile notice of a run whose numba cache is empty. No timing is asserted.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import BIN, scale

from ground_tools import warmup
from ground_tools.bench import FLOORS, bench_codec, format_results, timing
from ground_tools.cli import build_parser

HEAVY = ("numpy", "numba", "scipy", "rerun", "pymavlink")


def test_timing_reports_median_mean_p90_p99() -> None:
    samples = np.arange(1, 101, dtype=np.float64) * 1e-6  # 1 .. 100 us
    samples[-1] = 1.0  # one stall of a second: the mean sees it, the median does not
    got = timing("x_us", samples)
    assert set(got) == {"x_us", "x_us_mean", "x_us_p90", "x_us_p99"}
    assert got["x_us"] == pytest.approx(50.5)
    assert got["x_us_p90"] == pytest.approx(90.1)
    assert got["x_us_p99"] > 99.0
    assert got["x_us_mean"] == pytest.approx((sum(range(1, 100)) + 1e6) / 100)
    assert timing("t_s", [0.5, 0.25, 1.0], 1.0)["t_s"] == 0.5
    with pytest.raises(ValueError):
        timing("none", [])


def test_each_figure_is_printed_beside_its_floor() -> None:
    text = format_results({"lockstep_cycle_us": 120.0, "udp_pingpong_us": 12.5, "quick": True})
    line = next(ln for ln in text.splitlines() if ln.startswith("lockstep_cycle_us"))
    assert "floor udp_pingpong_us 12.500" in line
    assert set(FLOORS.values()) >= {"udp_pingpong_us", "python_start_s"}


def test_codec_figure_decodes_its_own_frames() -> None:
    got = bench_codec(repeats=50)
    assert got["codec_us_per_message"] > 0.0
    assert got["codec_us_per_message_p99"] >= got["codec_us_per_message"]
    # The compiled codec's figure, measured in the same run (issue 16: it is wired in now).
    assert got["codec_us_per_message_compiled"] > 0.0
    assert got["codec_us_per_message_compiled_p99"] >= got["codec_us_per_message_compiled"]


def test_udp_pingpong_floor_between_two_processes() -> None:
    from ground_tools.bench import _pingpong_round
    from ground_tools.pingpong import lockstep_sizes

    sizes = lockstep_sizes()
    assert all(12 < n < 280 for n in sizes)  # MAVLink 2 frames: header + payload + checksum
    times = _pingpong_round(sizes, 200)
    assert len(times) == 200 and min(times) > 0.0


def _imports_after(argv: list[str]) -> list[str]:
    code = (
        "import sys\nfrom ground_tools.cli import main\ntry:\n    main(sys.argv[1:])\n"
        "except SystemExit:\n    pass\n"
        f"print('loaded:', *(m for m in {HEAVY!r} if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True,
                         timeout=scale(60), check=True)  # fmt: skip
    last = out.stdout.splitlines()[-1]
    assert last.startswith("loaded:")
    return last.split()[1:]


def test_help_imports_none_of_the_heavy_packages() -> None:
    """`auv-ground --help` took 0.65 s because numpy, numba and scipy loaded first (issue 16)."""
    assert _imports_after(["--help"]) == []
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    for name in sub.choices:  # type: ignore[union-attr]
        assert _imports_after([name, "--help"]) == [], name


def test_what_the_parser_writes_out_matches_its_home() -> None:
    from ground_tools.commands import DISTURBANCES
    from vehicle_sim.disturbances import NAMES

    assert tuple(sorted(NAMES)) == DISTURBANCES


def test_a_cold_cache_is_said_before_the_compile(tmp_path: Path) -> None:
    """A first run sat silent for about 10 s while numba compiled (issue 16)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "empty")}
    proc = subprocess.Popen(
        [str(BIN / "auv-ground"), "reproduce", "--scenario", "2", "--methods", "aftfontsmc",
         "--duration", "10"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    try:
        assert proc.stderr is not None
        first = proc.stderr.readline().strip()
    finally:
        proc.kill()
        proc.wait(timeout=scale(30))
    assert first == warmup.NOTICE


def test_the_cold_check_reads_the_cache_index(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cache = tmp_path / "cache"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    assert warmup.kernels_cold()
    tag = f"py{sys.version_info.major}{sys.version_info.minor}.nbi"
    folder = cache / "some" / "path"
    folder.mkdir(parents=True)
    for _, name in warmup.SENTINELS[:-1]:
        (folder / f"{name}-10.{tag}").write_bytes(b"")
    assert warmup.kernels_cold()  # one sentinel still missing
    last = folder / f"{warmup.SENTINELS[-1][1]}-10.{tag}"
    last.write_bytes(b"")
    assert not warmup.kernels_cold()
    old = time.time() - 10 * 365 * 86400  # an index older than its source is stale
    os.utime(last, (old, old))
    assert warmup.kernels_cold()
