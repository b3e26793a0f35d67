"""Recordings after the fact: read them back, add the simulator's truth, view, report, plot.

* :func:`read_recording` reads a .rrd with rerun's own reader (``rerun.chunk.RrdReader``) into
  per-entity arrays on the ``sim_time`` timeline. A recording whose writer was killed has no
  footer; its chunks still read. One cut mid-message does not (the reader stops at the first
  bad frame), and :func:`recover` rewrites it with the viewer's own tool
  (``rerun rrd optimize --continue-on-error``), which keeps every whole chunk and adds the footer.
* :func:`write_truth` puts the simulator's ground truth (the disturbance it applied) of a process
  run into a second file with the controller's recording id, so the viewer merges the two.
* :func:`inspect` opens the viewer that ships with the SDK (bound to 127.0.0.1), or renders
  one screenshot headlessly where a Vulkan driver is installed, once the viewer has loaded
  every file and drawn it (:func:`_settled_screenshot`).
* :func:`report` prints Table 3 of a recording or of the plain-data logs (the controller's
  flight log, ``reproduce --out`` NPZ files), and draws the paper's figures as PNG files.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from auv_core.files import write_atomic
from auv_core.kinematics import FloatArray
from auv_core.tablelog import SUFFIXES
from controller_service.telemetry import (
    ACTUATORS,
    DISTURBANCES,
    DOF_ERRORS,
    SLIDING,
    TIMELINE,
    VELOCITIES,
)
from ground_tools.metrics import DOF, reaching_time

VULKAN_HINT = (
    "rendering needs a Vulkan driver; a software one works without a GPU: "
    "apt-get install mesa-vulkan-drivers (Debian, Ubuntu), then run this again"
)


class RecordingError(ValueError):
    """A recording or log that cannot be read; the message says what to do."""


def viewer() -> str:
    """The rerun viewer that ships with the SDK (beside this interpreter), else the PATH's."""
    local = Path(sys.executable).parent / "rerun"
    found = str(local) if local.exists() else shutil.which("rerun")
    if found is None:
        raise RecordingError("the rerun viewer is not installed (pip install rerun-sdk==0.41.0)")
    return found


def read_recording(path: Path) -> dict[str, tuple[FloatArray, FloatArray]]:
    """entity path -> (times (n,), values (n, k)) of every Scalars and Transform3D entity,
    sorted by time, plus the text log under ``<run>/events`` as values of indices."""
    import pyarrow as pa
    import pyarrow.compute as pc
    from rerun.chunk import RrdReader

    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    acc: dict[str, tuple[list[FloatArray], list[FloatArray]]] = defaultdict(lambda: ([], []))
    try:
        chunks = list(RrdReader(str(path)).stream())
    except (RuntimeError, OSError) as exc:
        raise RecordingError(f"{path}: {exc}; try `auv-ground report --recover {path}`") from exc
    for ch in chunks:
        if ch.is_static or TIMELINE not in ch.timeline_names:
            continue
        rb = ch.to_record_batch()
        names = rb.schema.names
        t = rb.column(TIMELINE).cast(pa.int64()).to_numpy() / 1e9
        if "Scalars:scalars" in names:
            col = rb.column("Scalars:scalars")
        elif "Transform3D:translation" in names:
            col = rb.column("Transform3D:translation")
        else:
            continue
        while pa.types.is_list(col.type) or pa.types.is_fixed_size_list(col.type):
            col = pc.list_flatten(col)  # rows of lists (of fixed-size vectors) to plain values
        flat = col.to_numpy(zero_copy_only=False)
        acc[ch.entity_path][0].append(t)
        acc[ch.entity_path][1].append(flat.reshape(len(t), -1).astype(np.float64))
    out: dict[str, tuple[FloatArray, FloatArray]] = {}
    for entity, (ts, vs) in acc.items():
        t = np.concatenate(ts)
        order = np.argsort(t, kind="stable")
        out[entity] = (t[order], np.concatenate(vs)[order])
    return out


def read_events(path: Path) -> list[tuple[str, float, str]]:
    """(entity, sim time, text) of every text log entry, in time order."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    found: list[tuple[str, float, str]] = []
    for ch in RrdReader(str(path)).stream():
        rb = ch.to_record_batch()
        if "TextLog:text" not in rb.schema.names or TIMELINE not in rb.schema.names:
            continue
        t = rb.column(TIMELINE).cast(pa.int64()).to_numpy() / 1e9
        for ti, text in zip(t, rb.column("TextLog:text").to_pylist(), strict=True):
            found.append(
                (ch.entity_path, float(ti), str(text[0] if isinstance(text, list) else text))
            )
    return sorted(found, key=lambda e: e[1])


def verify(path: Path) -> tuple[bool, str]:
    """``rerun rrd verify``: (passed, what it printed)."""
    res = subprocess.run([viewer(), "rrd", "verify", str(path)], capture_output=True, text=True,
                         timeout=300, check=False)  # fmt: skip
    return res.returncode == 0, (res.stdout + res.stderr).strip()


def recover(path: Path, out: Path) -> Path:
    """A killed run's recording rewritten whole, with its footer (module docstring)."""
    cmd = [viewer(), "rrd", "optimize", "--continue-on-error", str(path), "-o", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
    if res.returncode != 0 or not out.exists():
        raise RecordingError(f"{path}: could not be recovered: {res.stderr.strip()[-300:]}")
    return out


def write_truth(
    path: Path, *, recording_id: str, run: str, t: FloatArray, tau_d: FloatArray
) -> None:
    """The simulator's disturbance of a process run, as ``<run>/disturbance`` in a file that
    the viewer merges with the controller's recording (same recording id)."""
    import rerun as rr

    rec = rr.RecordingStream("auv-stack", recording_id=recording_id)
    rec.set_log_time_enabled(False)
    rec.save(path)
    rec.log(f"/{run}/disturbance", rr.SeriesLines(names=[f"{run} {d}" for d in DISTURBANCES]),
            static=True)  # fmt: skip
    step = max(1, len(t) // 100_000)
    rec.send_columns(f"/{run}/disturbance",
                     indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(t)[::step])],
                     columns=rr.Scalars.columns(scalars=np.asarray(tau_d)[::step]))  # fmt: skip
    rec.disconnect()


def _free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def inspect(paths: list[Path], screenshot: Path | None = None, *, size: str = "1600x900") -> int:
    """Open the viewer on ``paths`` (bound to 127.0.0.1); or render one PNG headlessly."""
    for p in paths:
        if not p.exists():
            raise RecordingError(f"{p}: no such file")
    port = _free_tcp_port()
    cmd = [viewer(), *map(str, paths), "--bind", "127.0.0.1", "--port", str(port)]
    if screenshot is None:
        return subprocess.call(cmd)
    with tempfile.TemporaryFile() as err:
        proc = subprocess.Popen([*cmd, "--headless", "--window-size", size],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err,
                                start_new_session=True)  # fmt: skip
        try:
            png = _settled_screenshot(proc, f"rerun+http://127.0.0.1:{port}/proxy")
        except RecordingError as exc:
            err.seek(0)
            tail = err.read().decode(errors="replace").strip().splitlines()[-1:] or [""]
            print(f"auv-ground inspect: no screenshot: {exc} ({tail[0][:200]})\n{VULKAN_HINT}",
                  file=sys.stderr)  # fmt: skip
            return 1
        finally:
            _stop_viewer(proc)
    write_atomic(screenshot, png)
    print(f"wrote {screenshot}")
    return 0


#: How long a headless viewer may take to answer, to load the files, and to paint them all.
VIEWER_START_S, LOAD_S, PAINT_S = 60.0, 300.0, 120.0


def _settled_screenshot(proc: subprocess.Popen[bytes], url: str) -> bytes:
    """The viewer's picture once it has loaded every file and stopped changing.

    The viewer's own ``--screenshot-to`` paints after a fixed number of frames: with a
    recording of some megabytes that is before the chunks are in, and every time series is
    still "Loading...". So wait until the viewer says nothing is loading and its recordings
    have data on a timeline, then take pictures until two in a row are the same (the plots
    have fetched their data and finished fitting their axes, the start-up notes have gone).
    """
    from rerun.experimental import ViewerClient

    def alive() -> None:
        if proc.poll() is not None:
            raise RecordingError(f"the headless viewer exited with {proc.returncode}")

    deadline = time.monotonic() + VIEWER_START_S
    while True:
        alive()
        try:
            client = ViewerClient.connect(url)
            state = client.get_state()
            break
        except ConnectionError as exc:  # not listening yet
            if time.monotonic() > deadline:
                raise RecordingError(f"the headless viewer did not answer: {exc}") from exc
            time.sleep(0.2)
    deadline = time.monotonic() + LOAD_S
    while (
        state.loading
        or not state.recordings
        or not all(any(tl.end is not None for tl in rec.timelines) for rec in state.recordings)
    ):
        alive()
        if time.monotonic() > deadline:
            raise RecordingError(f"still loading after {LOAD_S:g} s")
        time.sleep(0.2)
        state = client.get_state()
    deadline = time.monotonic() + PAINT_S
    last = client.take_screenshot()
    while True:
        alive()
        png = client.take_screenshot()
        if png == last:
            return png
        if time.monotonic() > deadline:
            print(f"auv-ground inspect: the picture still changes after {PAINT_S:g} s; "
                  "writing the latest", file=sys.stderr)  # fmt: skip
            return png
        last = png


def _stop_viewer(proc: subprocess.Popen[bytes]) -> None:
    """The headless viewer and its child (the SDK's launcher starts the binary) stopped."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
        try:
            proc.wait(timeout=10.0)
            return
        except subprocess.TimeoutExpired:
            continue


# -- reports ---------------------------------------------------------------------------------
def _series_from_recording(path: Path) -> dict[str, dict[str, Any]]:
    """Per run: t, errors (n, 6), position (n, 3), velocity pairs, actuators, sliding, lam."""
    data = read_recording(path)
    runs: dict[str, dict[str, Any]] = defaultdict(dict)
    for entity, (t, v) in data.items():
        parts = entity.strip("/").split("/")
        run, rest = parts[0], "/".join(parts[1:])
        runs[run][rest] = (t, v)
    out: dict[str, dict[str, Any]] = {}
    for run, ents in runs.items():
        if "errors" not in ents:
            continue
        t, err = ents["errors"]
        out[run] = {"t": t, "error": err, "source": f"{path} ({len(t)} rows)"}
        if "world/vehicle" in ents:
            out[run]["position"] = ents["world/vehicle"]
        vel = {v: ents[f"velocity/{v}"] for v, _ in VELOCITIES if f"velocity/{v}" in ents}
        out[run]["velocity"] = vel
        out[run]["actuators"] = {a: ents[f"actuators/{a}"] for a, _ in ACTUATORS
                                 if f"actuators/{a}" in ents}  # fmt: skip
        for name in ("sliding", "adaptive", "disturbance"):
            if name in ents:
                out[run][name] = ents[name]
    if not out:
        raise RecordingError(f"{path}: no run with errors in it (is it an auv-stack recording?)")
    return out


def _series_from_log(path: Path) -> dict[str, dict[str, Any]]:
    """The same from the controller's flight log (any of its formats) or a ``reproduce --out``
    file (an .npz with the same arrays, and tau_d)."""
    if path.suffix.lower() == ".npz" and path.exists():
        with np.load(path) as data:
            arrays = {k: np.asarray(data[k]) for k in data.files}
    else:
        from controller_service.flight_log import read_flight_log

        try:
            arrays = read_flight_log(path)
        except (OSError, ValueError) as exc:
            raise RecordingError(f"{path}: not a flight log ({exc})") from None
    if "eta" not in arrays or "eta_d" not in arrays:
        raise RecordingError(f"{path}: not a flight log or a reproduce --out file")
    keep = np.all(np.isfinite(arrays["eta_d"]), axis=1)  # only what was followed
    if not np.any(keep):
        raise RecordingError(f"{path}: nothing was followed in it (eta_d is NaN throughout)")
    t = arrays["t"][keep]
    eta, eta_d = arrays["eta"][keep], arrays["eta_d"][keep]
    err = eta - eta_d
    err[:, 3:] = np.remainder(err[:, 3:] + math.pi, 2.0 * math.pi) - math.pi
    run: dict[str, Any] = {"t": t, "error": err, "source": f"{path} ({len(t)} rows)",
                           "position": (t, eta[:, :3])}  # fmt: skip
    nu, nu_c = arrays["nu"][keep], arrays["nu_c"][keep]
    run["velocity"] = {v: (t, np.column_stack([nu[:, i], nu_c[:, i]]))
                       for i, (v, _) in enumerate(VELOCITIES)}  # fmt: skip
    act = arrays["actuators"][keep]
    run["actuators"] = {a: (t, act[:, i : i + 1]) for i, (a, _) in enumerate(ACTUATORS)}
    run["sliding"] = (t, arrays["sliding"][keep][:, [k for _, k in SLIDING]])
    run["adaptive"] = (t, arrays["lam"][keep])
    if "tau_d" in arrays:
        run["disturbance"] = (t, arrays["tau_d"][keep])
    return {path.stem: run}


def load_series(path: Path) -> dict[str, dict[str, Any]]:
    if path.suffix == ".rrd":
        return _series_from_recording(path)
    if path.suffix.lower() in SUFFIXES:
        return _series_from_log(path)
    raise RecordingError(f"{path}: give a .rrd recording or a flight log "
                         f"({', '.join(SUFFIXES)})")  # fmt: skip


def table(runs: dict[str, dict[str, Any]]) -> str:
    """Table 3 (x 10^-2) of each run, the sliding convergence times and final errors."""
    names = list(runs)
    head = f"{'Index (x 10^-2)':<17}" + "".join(f"{n[:14]:>15}" for n in names)
    lines = [head, "-" * len(head)]
    for metric, fn in (("MAE", np.abs), ("MSE", np.square)):
        per = {n: np.mean(fn(r["error"]), axis=0) for n, r in runs.items()}
        for i, dof in enumerate((*DOF, "total")):
            label = f"{metric}({dof}{'' if dof == 'total' else '_e'})"
            vals = [per[n].mean() if dof == "total" else per[n][i] for n in names]
            lines.append(f"{label:<17}" + "".join(f"{100 * v:15.2f}" for v in vals))
    lines.append("")
    for n, r in runs.items():
        conv = ""
        if "sliding" in r:
            ts, s = r["sliding"]
            conv = "  ".join(f"{name} {reaching_time(ts, s[:, j], 0.05):.2f} s"
                             for j, (name, _) in enumerate(SLIDING))  # fmt: skip
        final = float(np.linalg.norm(r["error"][-1, :3]))
        lines.append(f"{n}: {r['source']}; final position error {final:.3f} m")
        if conv:
            lines.append(f"  sliding convergence (5% of peak): {conv}")
    return "\n".join(lines)


def plots(runs: dict[str, dict[str, Any]], out_dir: Path) -> list[Path]:
    """The paper's figures as PNG files: trajectory, errors, velocities, inputs, sliding."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        path = out_dir / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    fig = plt.figure(figsize=(11, 5))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    for n, r in runs.items():
        if "position" not in r:
            continue
        p = r["position"][1]
        ax3.plot(p[:, 1], p[:, 0], -p[:, 2], label=n)
        ax2.plot(p[:, 1], p[:, 0], label=n)
    ax3.set(xlabel="east [m]", ylabel="north [m]", zlabel="-depth [m]", title="trajectory")
    ax2.set(xlabel="east [m]", ylabel="north [m]", title="X-Y plane", aspect="equal")
    ax2.legend(fontsize=7)
    save(fig, "trajectory.png")

    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    for i, ax in enumerate(axes.T.ravel()):
        for n, r in runs.items():
            ax.plot(r["t"], r["error"][:, i], label=n, lw=0.8)
        ax.set(ylabel=DOF_ERRORS[i])
    axes[0, 0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set(xlabel="time [s]")
    save(fig, "errors.png")

    groups = (
        ("velocities.png", [(f"velocity/{v}", f"{v} [{u}] (dashed: {v}_c)")
                            for v, u in VELOCITIES], "velocity"),
        ("inputs.png", [(a, label) for a, label in ACTUATORS], "actuators"),
    )  # fmt: skip
    for fname, items, key in groups:
        fig, axes = plt.subplots(len(items) // 2, 2, figsize=(11, 2.2 * len(items) // 2 + 1),
                                 sharex=True, squeeze=False)  # fmt: skip
        for ax, (name, label) in zip(axes.T.ravel(), items, strict=True):
            short = name.split("/")[-1]
            for n, r in runs.items():
                series = r.get(key, {}).get(short)
                if series is None:
                    continue
                t, v = series
                line = ax.plot(t, v[:, 0], lw=0.8, label=n)[0]
                if key == "velocity" and v.shape[1] > 1:
                    ax.plot(t, v[:, 1], "--", lw=0.8, color=line.get_color())
                if key == "actuators" and v.shape[1] == 3:  # the limits, as recorded
                    ax.plot(t, v[:, 1], ":", t, v[:, 2], ":", lw=0.8, color="grey")
            ax.set(ylabel=label)
        axes[0, 0].legend(fontsize=7)
        for ax in axes[-1]:
            ax.set(xlabel="time [s]")
        save(fig, fname)

    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    for j, ax in enumerate(axes.T.ravel()):
        for n, r in runs.items():
            if "sliding" in r:
                ax.plot(r["sliding"][0], r["sliding"][1][:, j], lw=0.8, label=n)
        ax.set(ylabel=SLIDING[j][0])
    axes[0, 0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set(xlabel="time [s]")
    save(fig, "sliding.png")
    return written


def report(path: Path, plots_dir: Path | None) -> str:
    runs = load_series(path)
    text = table(runs)
    if plots_dir is not None:
        files = plots(runs, plots_dir)
        text += "\n\nfigures: " + ", ".join(str(f) for f in files)
    return text
