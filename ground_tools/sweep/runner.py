"""Running a sweep's points: one closed-loop run each, on local processes or a Dask cluster.

Each point runs through :func:`ground_tools.studies.run_one`, the code path of ``auv-ground
reproduce``. Its result is written to ``OUT/points/<key>.json`` the moment it arrives (an
atomic rename), so an interrupted sweep resumes where it stopped and a rerun skips what is
done. A point that raises, diverges or exceeds its wall-time budget becomes a record with its
``error`` and no metrics; the others go on.

Backends:

- ``local``: a pool of worker processes on this machine (default: one per core).
- ``dask``: Dask distributed. ``--address tcp://HOST:8786`` uses an existing scheduler (its
  workers need this package installed: ``pip install '.[cluster]'``); without an address a
  local cluster of ``--workers`` single-threaded worker processes is started for the run.
"""

from __future__ import annotations

import json
import os
import sys
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, TextIO

from auv_core.files import write_atomic
from ground_tools.sweep.spec import Point

BACKENDS = ("local", "dask")


class PointTimeout(RuntimeError):
    """A point ran past its wall-time budget."""


def run_point(point_dict: dict[str, Any]) -> dict[str, Any]:
    """Run one point (given as :meth:`Point.to_dict`) and return its record; never raises."""
    point = Point.from_dict(point_dict)
    record: dict[str, Any] = {"key": point.key, "pair": point.pair, **flat_axes(point)}
    wall0 = time.perf_counter()
    try:
        record.update(_metrics_of(point, wall0))
        record["error"] = None
    except Exception as exc:  # one bad point must never lose the others: record it
        record.update({"settled": None, "error": f"{type(exc).__name__}: {exc}",
                       "timed_out": isinstance(exc, PointTimeout)})  # fmt: skip
        if not isinstance(exc, PointTimeout | FloatingPointError):
            record["traceback"] = traceback.format_exc(limit=6)
    record.setdefault("timed_out", False)
    record["wall_s"] = time.perf_counter() - wall0
    return record


def _metrics_of(point: Point, wall0: float) -> dict[str, Any]:
    from ground_tools.metrics import metrics_of
    from ground_tools.studies import StudySpec, run_one
    from ground_tools.sweep.setup import setup

    parts = setup(point)
    spec = StudySpec(
        scenario=point.scenario, methods=(point.method,), duration_s=point.duration_s,
        dt_s=point.dt_s, seed=point.seed, current_n=point.current_n, window_s=point.window_s,
    )  # fmt: skip

    def watchdog(fraction: float) -> None:
        spent = time.perf_counter() - wall0
        if spent > point.budget_s:
            raise PointTimeout(
                f"stopped after {spent:.1f} s of wall time (budget "
                f"{point.budget_s:g} s), {100 * fraction:.0f}% simulated"
            )

    result = run_one(spec, point.method, point.subcase, progress=watchdog, **parts)
    metrics = metrics_of(result.sums, wall_s=result.wall_s)
    for key in ("wall_s", "realtime_factor"):
        metrics.pop(key, None)
    return metrics


def flat_axes(point: Point) -> dict[str, Any]:
    """A point's axes as the flat fields of its record (what the JSON and CSV rows show)."""
    ini = point.initial
    return {
        "method": point.method, "scenario": point.scenario, "subcase": point.subcase,
        "seed": point.seed, "gains": point.gains, "initial_label": ini.label,
        "initial_state": _start_vector(point), "current_n": list(point.current_n),
        "dt_s": point.dt_s, "duration_s": point.duration_s, "window_s": point.window_s,
        "vehicle": dict(point.vehicle), "params": dict(point.params),
        "perturbation": dict(point.perturbation), "perturbation_draw": point.perturbation_draw,
    }  # fmt: skip


def _start_vector(point: Point) -> list[float]:
    from ground_tools.sweep.setup import initial_state

    state = initial_state(point.initial, point.scenario, point.subcase)
    return [float(v) for v in (*state.eta, *state.nu)]


# --- the output folder ---------------------------------------------------------------------


class Store:
    """Finished points in ``OUT/points/<key>.json``; what is there is not run again."""

    def __init__(self, out_dir: Path) -> None:
        self.dir = out_dir / "points"
        self.dir.mkdir(parents=True, exist_ok=True)
        probe = self.dir / ".write-probe"
        probe.write_text("ok", encoding="utf-8")  # an unwritable folder fails before any run
        probe.unlink()

    def load(self, key: str) -> dict[str, Any] | None:
        path = self.dir / f"{key}.json"
        try:
            rec = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return None
        except (OSError, ValueError):
            return None  # a damaged file: run the point again
        return rec if isinstance(rec, dict) and rec.get("key") == key else None

    def save(self, record: dict[str, Any]) -> None:
        write_atomic(self.dir / f"{record['key']}.json",
                     json.dumps(record, indent=1, allow_nan=False) + "\n")  # fmt: skip


# --- backends ------------------------------------------------------------------------------


def _local(todo: list[dict[str, Any]], workers: int) -> Iterator[dict[str, Any]]:
    """Run on a pool of worker processes; a worker that dies costs only its own point.

    A dead worker (a crash, the OOM killer) breaks a whole ProcessPoolExecutor and every point
    in flight with it. Those points are suspects: each runs again alone, so only the one that
    kills its worker again is recorded as failed, and a fresh pool takes the rest.
    """
    queue = deque(todo)
    suspects: deque[dict[str, Any]] = deque()
    while queue or suspects:
        if suspects:
            yield from _pool(deque([suspects.popleft()]), 1, suspects, alone=True)
        else:
            yield from _pool(queue, workers, suspects, alone=False)


def _pool(
    queue: deque[dict[str, Any]], workers: int, suspects: deque[dict[str, Any]], *, alone: bool
) -> Iterator[dict[str, Any]]:
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    # fork: the workers inherit the imported, compiled modules (spawn re-imports per worker).
    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    running: dict[Any, dict[str, Any]] = {}
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(method)) as pool:
        try:
            # A short queue, so that a Ctrl-C cancels what has not started.
            while queue and len(running) < 2 * workers:
                _submit(pool, queue, running)
            while running:
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in done:
                    d = running.pop(fut)
                    if isinstance(fut.exception(), BrokenProcessPool):
                        if alone:
                            yield _result(fut, d)  # it killed its worker on its own: its fault
                        else:
                            suspects.append(d)
                        continue
                    yield _result(fut, d)
                    if queue:
                        _submit(pool, queue, running)
        except BrokenProcessPool:
            pass  # raised by submit on a pool that just broke: what ran is handled below
        except BaseException:
            for fut in running:
                fut.cancel()
            raise
    for fut, d in running.items():  # in flight when the pool broke
        if fut.done() and not isinstance(fut.exception(), BrokenProcessPool):
            yield _result(fut, d)
        else:
            suspects.append(d)


def _submit(pool: Any, queue: deque[dict[str, Any]], running: dict[Any, dict[str, Any]]) -> None:
    """The next point of ``queue`` to ``pool``; it stays queued if the pool has broken."""
    d = queue.popleft()
    try:
        running[pool.submit(run_point, d)] = d
    except BaseException:
        queue.appendleft(d)
        raise


def _result(fut: Any, point_dict: dict[str, Any]) -> dict[str, Any]:
    """The record of a future; a worker that died becomes an error record of its point."""
    try:
        rec: dict[str, Any] = fut.result()
        return rec
    except Exception as exc:
        point = Point.from_dict(point_dict)
        return {"key": point.key, "pair": point.pair, **flat_axes(point), "settled": None,
                "timed_out": False, "wall_s": None,
                "error": f"worker failed: {type(exc).__name__}: {exc}"}  # fmt: skip


def _dask(
    todo: list[dict[str, Any]], workers: int, address: str | None
) -> Iterator[dict[str, Any]]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ValueError(
            "the dask backend needs Dask distributed: pip install '.[cluster]'"
        ) from None
    cluster = None
    if address is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=40)  # fmt: skip
        client = Client(cluster)
    else:
        client = Client(address, timeout=30)
    try:
        futures = {client.submit(run_point, d, key=f"point-{Point.from_dict(d).key}",
                                 pure=False): d for d in todo}  # fmt: skip
        try:
            for fut in as_completed(futures):
                yield _result(fut, futures[fut])
        except BaseException:
            client.cancel(list(futures))
            raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def dask_workers(address: str) -> int:
    """How many worker threads an existing Dask scheduler has (for the report)."""
    from distributed import Client

    with Client(address, timeout=30) as client:
        return int(sum(client.nthreads().values()))


# --- the sweep ---------------------------------------------------------------------------


class Progress:
    """Points done out of the total, failures, elapsed time and an ETA, on one line."""

    def __init__(self, total: int, skipped: int, stream: TextIO = sys.stderr) -> None:
        self.total, self.skipped, self.stream = total, skipped, stream
        self.done = self.failed = 0
        self.t0 = time.monotonic()
        self.tty = stream.isatty()
        self._last_line = 0.0

    def update(self, record: dict[str, Any]) -> None:
        self.done += 1
        self.failed += record.get("error") is not None
        now = time.monotonic()
        todo = self.total - self.skipped
        elapsed = now - self.t0
        eta = elapsed / self.done * (todo - self.done)
        pct = int(100 * self.done / max(todo, 1))
        line = (f"{self.skipped + self.done}/{self.total} points ({pct}% of this run), "
                f"{self.failed} failed, {_clock(elapsed)} elapsed, ETA {_clock(eta)}")  # fmt: skip
        if self.tty:
            bar = "#" * (pct // 4) + "." * (25 - pct // 4)
            self.stream.write(f"\r[{bar}] {line}\033[K")
            if self.done == todo:
                self.stream.write("\n")
            self.stream.flush()
        elif now - self._last_line >= 10.0 or self.done == todo:
            self._last_line = now
            self.stream.write(line + "\n")
            self.stream.flush()


def _clock(s: float) -> str:
    s = max(0, round(s))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


def run_points(
    points: Iterable[Point],
    *,
    out_dir: Path,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    retry_failed: bool = False,
    progress: Callable[[dict[str, Any]], None] | None = None,
    stream: TextIO | None = sys.stderr,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Run every point not already in ``out_dir``; return all records in the points' order.

    The second value says what ran: backend, workers, points run and skipped, wall time.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose {', '.join(BACKENDS)}")
    points = list(points)
    if workers is None:
        workers = os.cpu_count() or 1
    if workers < 1:
        raise ValueError("--workers must be at least 1")
    store = Store(out_dir)
    records: dict[str, dict[str, Any]] = {}
    for p in points:
        rec = store.load(p.key)
        if rec is not None and not (retry_failed and rec.get("error") is not None):
            # How points pair is the spec's reading (method_gains), not the run's: recompute it.
            records[p.key] = {**rec, "pair": p.pair}
    todo = [p.to_dict() for p in points if p.key not in records]
    bar = Progress(len(points), len(records), stream) if stream is not None else None
    if stream is not None and records:
        stream.write(f"resuming: {len(records)} of {len(points)} points already in {store.dir}\n")
    t0 = time.perf_counter()
    if todo:
        results = _local(todo, min(workers, len(todo))) if backend == "local" else \
            _dask(todo, workers, address)  # fmt: skip
        for rec in results:
            store.save(rec)
            records[rec["key"]] = rec
            if bar is not None:
                bar.update(rec)
            if progress is not None:
                progress(rec)
    info = {"backend": backend, "workers": workers if address is None else dask_workers(address),
            "address": address, "points_run": len(todo), "points_skipped": len(points) - len(todo),
            "wall_s": time.perf_counter() - t0}  # fmt: skip
    return [records[p.key] for p in points], info
