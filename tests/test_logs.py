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
    if importlib.util.find_spec("polars") is not None:
        import polars

        assert polars.read_ipc_stream(truth).height == len(table["t_s"])
    # What the operator's tools make of the killed run's flight log.
    from ground_tools.recordings import report

    assert "MAE(total)" in report(flight, None)


def test_a_controller_that_lost_its_vehicle_has_logged_every_state_it_answered(
    processes: Processes, tmp_path: Path
) -> None:
    """Once the link is lost no row is coming: the rows held are written, not kept back."""
    flight = tmp_path / "flight.arrows"
    sim, ctl = _pair(processes, ctl=("--flight-log", str(flight)))
    reached = wait_sim_time(ctl.address, 5.0)
    sim.signal(signal.SIGSTOP)
    last = wait_sim_time(ctl.address, reached - 0.005)  # the state it answered last, or before
    sim.kill()
    ctl.wait_log("vehicle link lost", timeout=30.0)
    ctl.kill()
    assert read_flight_log(flight)["t"][-1] >= last


def _rss_mb_pair(sim: Proc, ctl: Controller) -> tuple[float, float]:
    return rss_mb(sim.pid), rss_mb(ctl.pid)


#: Memory a lockstep run may gain per simulated second once it runs (kB/s); the old code, which
#: kept every row, gained 35 (simulator) and 62 (controller) with both logs on.
MAX_GROWTH_KB_PER_S = 2.0


# Without logs the run keeps no rows either (test_no_path_keeps_no_rows checks the writer); the
# long process run of that case is in the slow set, to keep the default suite in its budget.
@pytest.mark.parametrize(
    "logs",
    [pytest.param(True, id="both_logs"), pytest.param(False, id="no_logs", marks=pytest.mark.slow)],
)
def test_memory_stays_flat_over_a_long_lockstep_run(
    processes: Processes, tmp_path: Path, logs: bool
) -> None:
    sim_args: tuple[str, ...] = ("--truth-log", str(tmp_path / "truth.arrows")) if logs else ()
    ctl_args: tuple[str, ...] = ("--flight-log", str(tmp_path / "flight.arrows")) if logs else ()
    sim, ctl = _pair(processes, sim=sim_args, ctl=ctl_args)
    # Past the start (imports, first batches, allocator warm-up), then a long stretch: the old
    # code's growth is linear, what an allocator takes once now and then is not.
    t1 = wait_sim_time(ctl.address, 200.0)
    before = _rss_mb_pair(sim, ctl)
    t2 = wait_sim_time(ctl.address, t1 + 1000.0, timeout=600.0)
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


# -- the streamed table, in-process -------------------------------------------------------------
def _rows(n: int, width: int, seed: int = 0) -> np.ndarray:
    rows = np.random.default_rng(seed).normal(size=(n, width)) * 10.0 ** np.arange(width)
    rows[:, 0] = 0.01 * np.arange(n)  # the time column the batches are measured in
    rows[3, 1:4] = (np.nan, np.inf, 5e-324)  # every float survives, as it is
    return rows


@pytest.mark.parametrize("suffix", [".arrows", ".arrow", ".csv", ".npz"])
def test_every_format_round_trips_bit_for_bit(tmp_path: Path, suffix: str) -> None:
    from auv_core.tablelog import TableLog, read_columns

    names = [f"c{i}" for i in range(5)]
    rows = _rows(1234, 5)
    log = TableLog(tmp_path / f"log{suffix}", names)
    for row in rows:
        log.append(row)
    log.close()
    log.close()  # twice: nothing more
    got = read_columns(tmp_path / f"log{suffix}", names)
    for i, name in enumerate(names):
        np.testing.assert_array_equal(got[name], rows[:, i], err_msg=name)
    assert log.rows == len(rows)
    assert [p.name for p in tmp_path.iterdir()] == [f"log{suffix}"]  # no partial file left


def test_a_streamed_csv_is_the_csv_written_whole(tmp_path: Path) -> None:
    from auv_core.files import csv_text
    from auv_core.tablelog import TableLog

    names = ["t", "a", "b", "c"]
    rows = _rows(300, 4)
    log = TableLog(tmp_path / "log.csv", names)
    for row in rows:
        log.append(row)
    log.close()
    assert (tmp_path / "log.csv").read_text() == csv_text(rows, names)


def test_a_cut_arrow_stream_keeps_its_complete_batches(tmp_path: Path) -> None:
    """What SIGKILL leaves, and worse: a stream with no end marker, cut inside a batch."""
    from auv_core.tablelog import BATCH_S, TableLog, read_columns

    path = tmp_path / "log.arrows"
    rows = _rows(1000, 4)
    log = TableLog(path, ["t", "a", "b", "c"])
    sizes = []
    for row in rows:
        log.append(row)
        sizes.append(path.stat().st_size)
    # Never closed (the process died): every row up to the last written batch is there.
    got = read_columns(path, ["t", "a", "b", "c"])
    n = len(got["t"])
    assert rows[-1, 0] - got["t"][-1] <= BATCH_S
    np.testing.assert_array_equal(got["a"], rows[:n, 1])
    # Cut in the middle of the last batch: the batches before it stand.
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 100])
    cut = read_columns(path, ["t", "a", "b", "c"])
    assert 0 < len(cut["t"]) < n
    np.testing.assert_array_equal(cut["b"], rows[: len(cut["t"]), 2])
    assert len(set(sizes)) > 10  # it was written as it went, batch by batch


def test_a_killed_npz_log_is_read_from_its_partial_stream(tmp_path: Path) -> None:
    from vehicle_sim.truthlog import open_truth_log

    rows = _rows(500, len(COLUMNS))
    log = open_truth_log(tmp_path / "truth.npz")
    for row in rows:
        log.append(row)
    assert not (tmp_path / "truth.npz").exists()  # converted only at close
    got = read_table(tmp_path / "truth.npz")  # from truth.npz.partial.arrows
    assert 0 < len(got["t_s"]) < len(rows)
    np.testing.assert_array_equal(got["x_m"], rows[: len(got["t_s"]), 1])
    log.close()
    assert [p.name for p in tmp_path.iterdir()] == ["truth.npz"]
    np.testing.assert_array_equal(read_table(tmp_path / "truth.npz")["x_m"], rows[:, 1])


def test_the_flight_log_keeps_its_arrays_by_field_in_every_format(tmp_path: Path) -> None:
    from controller_service.flight_log import write_flight_log

    rows = _rows(200, FLIGHT_LOG.size)
    for suffix in (".npz", ".arrows", ".csv"):
        write_flight_log(tmp_path / f"f{suffix}", rows)
        got = read_flight_log(tmp_path / f"f{suffix}")
        assert list(got) == list(FLIGHT_LOG)
        for name, want in FLIGHT_LOG.split(rows).items():
            np.testing.assert_array_equal(got[name], want, err_msg=f"{suffix} {name}")
    with np.load(tmp_path / "f.npz") as data:  # the named arrays of the old format
        assert data["eta"].shape == (200, 6) and data["t"].shape == (200,)


def test_the_truth_log_fills_tau_d_from_its_time_column(tmp_path: Path) -> None:
    from vehicle_sim.disturbances import make_disturbance
    from vehicle_sim.truthlog import TRUTH, field, open_truth_log

    dist = make_disturbance("scenario2", seed=4)
    rows = _rows(700, TRUTH.size)
    log = open_truth_log(tmp_path / "truth.arrows", dist)
    for row in rows:
        log.append(row)
    log.close()
    table = read_table(tmp_path / "truth.arrows")
    want = np.array([dist.tau_d(t) for t in rows[:, TRUTH.index("t")]])
    np.testing.assert_array_equal(field(table, "tau_d"), want)


def test_no_path_keeps_no_rows() -> None:
    from auv_core.tablelog import TableLog

    log = TableLog(None, ["t", "x"])
    for k in range(10_000):
        log.append(np.array([0.01 * k, 1.0]))
    assert log.rows == 10_000
    assert not hasattr(log, "_buf")  # not even one batch is held
    log.close()
    with pytest.raises(ValueError, match="closed"):
        log.append(np.array([0.0, 0.0]))


def test_running_percentiles_match_numpy_within_their_bins() -> None:
    from auv_core.percentiles import Percentiles

    rng = np.random.default_rng(7)
    values = np.concatenate([rng.lognormal(-7.0, 1.0, 20_000), [0.0, 2e-3, 5.0]])
    acc = Percentiles()
    assert acc.percentile(50) is None
    for v in values:
        acc.append(float(v))
    for q in (0, 1, 50, 90, 99, 99.9, 100):
        exact = float(np.percentile(values, q))
        got = acc.percentile(q)
        assert got is not None
        assert got == pytest.approx(exact, rel=1e-3, abs=1e-7), q
    assert acc.ms(100) == pytest.approx(5e3)
    for bad in (-1e-3, float("nan")):
        with pytest.raises(ValueError):
            acc.append(bad)


def test_a_full_disk_stops_the_log_not_the_run(tmp_path: Path) -> None:
    """A write that fails (ENOSPC, from /dev/full) ends the log with its reason; appending
    and closing go on without raising, so the process that logs keeps running."""
    import os

    from auv_core.tablelog import TableLog

    log = TableLog(tmp_path / "log.csv", ["t", "a"])
    os.close(log._fd)  # type: ignore[arg-type]
    log._fd = os.open("/dev/full", os.O_WRONLY)
    for k in range(3000):  # more than a batch: a write is attempted and fails
        log.append(np.array([k * 0.01, 1.0]))
    log.close()
    assert log.failed is not None and "stopped at row" in log.failed
    assert log.rows == 3000
