"""The truth and flight logs of real processes: what a SIGKILL leaves, the memory a long run
holds, and output paths checked before the run starts (issue 14, finding 8)."""

from __future__ import annotations

import importlib.util
import signal
from pathlib import Path

import numpy as np
import pytest
from conftest import Controller, Proc, Processes, run_program, wait_sim_time

from controller_service.flight_log import FLIGHT_LOG, read_flight_log
from ground_tools.bench import rss_mb
from vehicle_sim.truthlog import COLUMNS, read_table

#: What a SIGKILL may lose: at most this much of the end of a run (s, simulated and wall).
MAX_LOST_S = 1.0


def _pair(
    processes: Processes, *, sim: tuple[str, ...] = (), ctl: tuple[str, ...] = ()
) -> tuple[Proc, Controller]:
    realtime = ("--realtime",) if "--realtime" in sim else ()
    controller = processes.controller("--scenario", "2", "--autostart", *realtime, *ctl,
                                      log="ctl.log")  # fmt: skip
    simulator = processes.simulator("--scenario", "2", "--duration", "100000", *sim,
                                    port=controller.vehicle_port)  # fmt: skip
    return simulator, controller


@pytest.mark.parametrize("mode", ["--lockstep", "--realtime"])
def test_sigkill_loses_at_most_a_second_of_either_log(
    processes: Processes, tmp_path: Path, mode: str
) -> None:
    truth, flight = tmp_path / "truth.arrows", tmp_path / "flight.arrows"
    sim, ctl = _pair(processes, sim=(mode, "--truth-log", str(truth)),
                     ctl=("--flight-log", str(flight)))  # fmt: skip
    reached = wait_sim_time(ctl.address, 30.0 if mode == "--lockstep" else 3.0)
    # Freeze the simulator, learn (from the controller) how far it got, then kill both: the
    # simulator mid-exchange, the controller with no state coming in.
    sim.signal(signal.SIGSTOP)
    at_kill = wait_sim_time(ctl.address, reached - 0.005)
    sim.kill()
    ctl.kill()

    table = read_table(truth)
    assert table["t_s"][-1] >= at_kill - MAX_LOST_S, (table["t_s"][-1], at_kill)
    np.testing.assert_allclose(np.diff(table["t_s"]), 0.01, atol=1e-9)  # every row, in order
    fl = read_flight_log(flight)
    assert fl["t"][-1] >= at_kill - MAX_LOST_S, (fl["t"][-1], at_kill)
    assert fl["eta"].shape == (len(fl["t"]), 6)

    # The files are standard Arrow IPC streams: pyarrow (and pandas through it) read them.
    import pyarrow as pa

    with pa.OSFile(str(truth)) as fh:
        arrow = pa.ipc.open_stream(fh).read_all()
    assert arrow.column_names[: len(COLUMNS)] == list(COLUMNS)
    np.testing.assert_array_equal(arrow.column("t_s").to_numpy(), table["t_s"])
    if importlib.util.find_spec("pandas") is not None:
        frame = arrow.to_pandas()
        assert len(frame) == len(table["t_s"])


def _rss_mb_pair(sim: Proc, ctl: Controller) -> tuple[float, float]:
    return rss_mb(sim.pid), rss_mb(ctl.pid)


#: Memory a lockstep run may gain per simulated second once it runs (kB/s); the old code, which
#: kept every row, gained 35 (simulator) and 62 (controller) with both logs on.
MAX_GROWTH_KB_PER_S = 2.0


@pytest.mark.parametrize("logs", [True, False], ids=["both_logs", "no_logs"])
def test_memory_stays_flat_over_a_long_lockstep_run(
    processes: Processes, tmp_path: Path, logs: bool
) -> None:
    sim_args: tuple[str, ...] = ("--truth-log", str(tmp_path / "truth.arrows")) if logs else ()
    ctl_args: tuple[str, ...] = ("--flight-log", str(tmp_path / "flight.arrows")) if logs else ()
    sim, ctl = _pair(processes, sim=sim_args, ctl=ctl_args)
    # Past the start (imports, first batches, allocator warm-up), then a long stretch.
    t1 = wait_sim_time(ctl.address, 100.0)
    before = _rss_mb_pair(sim, ctl)
    t2 = wait_sim_time(ctl.address, t1 + 600.0, timeout=600.0)
    after = _rss_mb_pair(sim, ctl)
    sim.check_alive()
    ctl.check_alive()
    growth = {name: (b - a) * 1e3 / (t2 - t1) for name, a, b in
              zip(("auv-sim", "auv-controller"), before, after, strict=True)}  # fmt: skip
    print(f"RSS growth, kB per simulated second: {growth}")
    assert max(growth.values()) < MAX_GROWTH_KB_PER_S, (growth, before, after, t1, t2)


@pytest.mark.parametrize("where", ["missing", "file"])
@pytest.mark.parametrize(
    ("program", "flag", "suffix"),
    [
        ("auv-sim", "--truth-log", ".npz"),
        ("auv-sim", "--truth-log", ".csv"),
        ("auv-sim", "--stats-json", ".json"),
        ("auv-controller", "--flight-log", ".npz"),
    ],
)
def test_an_output_path_that_cannot_be_written_is_an_error_at_start(
    tmp_path: Path, program: str, flag: str, suffix: str, where: str
) -> None:
    """Before the run: with nothing on the other end of the link, neither process would ever
    reach its end, so only a check at start can answer."""
    (tmp_path / "file").write_text("a file, not a folder\n")
    target = tmp_path / where / f"out{suffix}"
    link = ["--listen", "127.0.0.1:0"] if program == "auv-sim" else ["--vehicle", "127.0.0.1:9"]
    if program == "auv-controller":
        link += ["--ground", "127.0.0.1:0", "--mission-store", "none"]
    res = run_program(program, *link, flag, str(target), timeout=60.0, cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    assert flag in res.stderr and str(target.parent) in res.stderr, res.stderr
    assert "Traceback" not in res.stderr
    assert not target.exists()


def test_open_loop_output_path_is_checked_before_the_run(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("a file, not a folder\n")
    target = tmp_path / "file" / "truth.npz"
    res = run_program("auv-sim", "--open-loop", "0.5,0,0,0", "--duration", "1", "--truth-log",
                      str(target))  # fmt: skip
    assert res.returncode == 2, res.stderr
    assert "--truth-log" in res.stderr and "Traceback" not in res.stderr, res.stderr
    assert "wrote" not in res.stdout  # refused before the run, not after it


def test_flight_log_columns_cover_its_layout() -> None:
    """Every slot of FLIGHT_LOG has its column in a flat log (pandas, polars see them)."""
    from controller_service.flight_log import COLUMNS as FLIGHT_COLUMNS

    assert len(FLIGHT_COLUMNS) == FLIGHT_LOG.size == len(set(FLIGHT_COLUMNS))
    assert FLIGHT_COLUMNS[:2] == ("t", "eta_0")
