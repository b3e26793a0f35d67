"""auv-ground demo: the main job end to end over real processes, and Ctrl-C in the middle."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import pytest
from conftest import Processes, auv_ground, program, scale, wait_for_text


def test_demo_runs_the_mission_and_matches_reproduce(tmp_path: Path) -> None:
    """Issue 5: the uploaded Scenario 2 mission tracks within 5% of the analytic reproduce."""
    out = tmp_path / "demo"
    demo = auv_ground("demo", "--out", str(out), timeout=600.0)
    assert demo.returncode == 0, demo.stderr[-2000:]
    assert "MAE(total)" in demo.stdout and "uploaded 102 items" in demo.stdout
    doc = json.loads((out / "metrics.json").read_text())
    ref = tmp_path / "reproduce.json"
    rep = auv_ground("reproduce", "--scenario", "2", "--methods", "aftfontsmc", "--json", str(ref),
                     timeout=600.0)  # fmt: skip
    assert rep.returncode == 0, rep.stderr[-2000:]
    ours = doc["runs"][0]["mae"]["total"]
    theirs = json.loads(ref.read_text())["runs"][0]["mae"]["total"]
    assert ours == pytest.approx(theirs, rel=0.05)
    assert doc["duration_s"] == pytest.approx(1000.0, abs=0.5)
    # The wait before the start ran at wall-clock pace: a second or two, not minutes.
    assert 0.0 < doc["mission_start_s"] < 30.0
    for name in ("truth.npz", "flight.npz", "controller.log", "sim.log"):
        assert (out / name).stat().st_size > 0
    # The recordings the demo saves by default: the controller's and the simulator's truth.
    from ground_tools.recordings import read_recording, verify

    for name in ("demo.rrd", "truth.rrd"):
        ok, text = verify(out / name)
        assert ok, text
    assert "/aftfontsmc/errors" in read_recording(out / "demo.rrd")
    t_d, tau_d = read_recording(out / "truth.rrd")["/aftfontsmc/disturbance"]
    assert tau_d.shape[1] == 6 and t_d[-1] > doc["mission_start_s"] + 999.0


def _children(pid: int) -> list[int]:
    kids: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        kids += [int(k) for k in (task / "children").read_text().split()]
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux /proc")
def test_ctrl_c_stops_the_demo_and_both_processes(processes: Processes, tmp_path: Path) -> None:
    demo = processes.start([program("auv-ground"), "demo", "--out", str(tmp_path)],
                           log="auv-ground-demo.log")  # fmt: skip
    wait_for_text(demo.log, "start: ACCEPTED", timeout=120.0,
                  what="the demo did not start its mission", proc=demo.popen)  # fmt: skip
    kids = _children(demo.pid)
    assert len(kids) == 2  # auv-controller and auv-sim
    # Under way: the controller has started the mission clock on a state of the simulator's.
    wait_for_text(tmp_path / "controller.log", "mission clock started", timeout=60.0)
    demo.signal(signal.SIGINT)
    assert demo.wait(60.0) == 130, demo.text()
    deadline = time.monotonic() + scale(10.0)
    while any(_alive(k) for k in kids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(k) for k in kids)
    assert (tmp_path / "truth.npz").exists()  # the simulator still wrote its log on the way out
