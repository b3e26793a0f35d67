"""The telemetry tap: the controller's diagnostics as a rerun recording (STYLE.md item 6).

The only module of the controller that imports rerun, and only when a sink is asked for. With
``--rerun off`` the tap is :class:`NullTap`, whose methods do nothing, so no archetype, array
or buffer is ever built. The control loop hands the tap whole blocks of rows (at least one
simulated second at a time, see :class:`BlockClock`, and the rest at the end), never one call
per scalar per step, and the tap sends each block with ``send_columns``, keeping the control
periods on its rate (``--rerun-hz``, default 20 rows per simulated second; the flight log
keeps every period).

Sinks (``--rerun``): ``off``; ``save:PATH.rrd`` (a file; the SDK's file sink writes what it is
sent every 200 ms, and the tap flushes after each block, so a run that is killed loses at most
its last simulated second); ``connect:URL`` (a running viewer, e.g.
``rerun+http://127.0.0.1:9876/proxy``); ``spawn`` (start the viewer that ships with the SDK);
``serve`` (a gRPC server on 127.0.0.1 only, for ``rerun --connect``: the SDK's own serve
functions bind every interface, so the tap sets a loopback gRPC sink itself).

Entities, under one subtree per run (the method's name) so that runs overlay in the viewer,
on the ``sim_time`` timeline (seconds of simulation time):

* ``world/vehicle`` the pose (NED translation, attitude quaternion) and ``world/vehicle/hull``
  the AUV2000's hull cylinder (1.729 m by 0.25 m, auv_core/data/auv2000.toml);
  ``world/reference`` the reference path (static, logged once per path); ``world/travelled``
  the path travelled, one strip per block (never re-logged whole);
* ``errors`` eta - eta_d (m, rad); ``velocity/u`` ... ``velocity/r`` each velocity with its
  command nu_c; ``actuators/thrust`` ... ``actuators/y_G`` each actuator command with its
  limits; ``sliding`` S_u, S_p, S_q, S_r; ``adaptive`` lam0..2; ``disturbance`` tau_d (N, N m,
  where the run knows it: in-process studies, and the simulator's truth after a process run);
* ``events`` mission events (item reached, mode changes) as text log entries.

The layout sent with the recording (:func:`blueprint`) puts the 3D view beside the time series
grouped as the paper's figures are (errors, velocities, inputs, sliding variables, adaptive
estimates, disturbances).
"""

from __future__ import annotations

import math
import os
import sys
import time
import uuid
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from auv_core.kinematics import FloatArray, quaternions
from controller_service.controller import OUTPUT

TIMELINE = "sim_time"
HULL_LENGTH_M, HULL_DIAMETER_M = 1.729, 0.25  # auv2000.toml [geometry]
DOF_ERRORS = ("x_e [m]", "y_e [m]", "z_e [m]", "phi_e [rad]", "theta_e [rad]", "psi_e [rad]")
VELOCITIES = (("u", "m/s"), ("v", "m/s"), ("w", "m/s"), ("p", "rad/s"), ("q", "rad/s"),
              ("r", "rad/s"))  # fmt: skip
ACTUATORS = (("thrust", "T_prop [N]"), ("rudder", "delta_R [rad]"), ("x_G", "x_G [m]"),
             ("y_G", "y_G [m]"))  # fmt: skip
SLIDING = (("S_u", 0), ("S_p", 3), ("S_q", 4), ("S_r", 5))
DISTURBANCES = ("X_d [N]", "Y_d [N]", "Z_d [N]", "K_d [N m]", "M_d [N m]", "N_d [N m]")
FLUSH_TIMEOUT_S = 5.0
#: Rows per simulated second in a recording. Every control period (100 Hz) costs about
#: 0.5 ms of encoding per simulated second, a third of what the in-process loop itself takes;
#: 20 Hz shows the paper's figures and keeps the tap under a tenth. --rerun-hz 100 keeps all.
DEFAULT_HZ = 20.0


class BlockClock:
    """When a block is due: once it spans ``min_sim_s`` of simulation and ``min_wall_s`` of wall
    time since the last one.

    In real time that is once per simulated second. A lockstep or in-process run is hundreds
    of times faster, and a block per simulated second would cost more than the run itself
    (each send_columns is about 0.2 ms); there the blocks are four per wall second instead.
    """

    def __init__(self, min_sim_s: float = 1.0, min_wall_s: float = 0.25) -> None:
        self.min_sim_s, self.min_wall_s = min_sim_s, min_wall_s
        self._t: float | None = None
        self._wall = time.monotonic()

    def due(self, t: float) -> bool:
        if self._t is None:
            self._t = t
        now = time.monotonic()
        if t - self._t >= self.min_sim_s and now - self._wall >= self.min_wall_s:
            self._t, self._wall = t, now
            return True
        return False


def actuator_limits(p: Any) -> dict[str, float]:
    """The actuators' limits from vehicle parameters (auv_core.vehicle.VehicleParams)."""
    return {
        "thrust": float(p.propeller.thrust_forward_max_N),
        "rudder": float(p.rudder.angle_max_rad),
        "x_G": float(p.x_g_max_m),
        "y_G": float(p.y_g_max_m),
    }


class TelemetryError(ValueError):
    """A --rerun value that cannot be used; the message says which forms work."""


class Tap(Protocol):
    enabled: bool

    def path(self, run: str, points: FloatArray) -> None: ...

    def rows(
        self,
        run: str,
        t: FloatArray,
        eta: FloatArray,
        eta_d: FloatArray,
        nu: FloatArray,
        out: FloatArray,
        tau_d: FloatArray | None = None,
    ) -> None: ...

    def event(self, run: str, t: float, text: str, level: str = "INFO") -> None: ...

    def close(self) -> None: ...


class NullTap:
    """Logging off: every call returns at once, nothing is built."""

    enabled = False

    def path(self, run: str, points: FloatArray) -> None:
        del run, points

    def rows(
        self,
        run: str,
        t: FloatArray,
        eta: FloatArray,
        eta_d: FloatArray,
        nu: FloatArray,
        out: FloatArray,
        tau_d: FloatArray | None = None,
    ) -> None:
        del run, t, eta, eta_d, nu, out, tau_d

    def event(self, run: str, t: float, text: str, level: str = "INFO") -> None:
        del run, t, text, level

    def close(self) -> None:
        pass


def parse_sink(text: str) -> tuple[str, str]:
    """``off``, ``save:PATH.rrd``, ``connect:URL``, ``spawn`` or ``serve`` -> (kind, argument)."""
    kind, _, arg = text.partition(":")
    if kind in ("off", "spawn", "serve") and not arg:
        return kind, ""
    if kind == "save" and arg.endswith(".rrd"):
        return kind, arg
    if kind == "connect" and arg:
        return kind, arg
    raise TelemetryError(f"--rerun {text!r}: use off, save:PATH.rrd, connect:URL, spawn or serve")


def make_tap(
    sink: str,
    *,
    runs: Sequence[str],
    limits: dict[str, float] | None = None,
    recording_id: str | None = None,
    log: Any = sys.stderr,
    hz: float = DEFAULT_HZ,
) -> Tap:
    """The tap for a --rerun value (NullTap for off; rerun is imported only otherwise)."""
    kind, arg = parse_sink(sink)
    if not (math.isfinite(hz) and 0.0 < hz <= 1000.0):
        raise TelemetryError(f"--rerun-hz must be in (0, 1000], got {hz}")
    if kind == "off":
        return NullTap()
    return RerunTap(kind, arg, runs=runs, limits=limits or {}, recording_id=recording_id,
                    log=log, hz=hz)  # fmt: skip


def wrapped_errors(eta: FloatArray, eta_d: FloatArray) -> FloatArray:
    err = eta - eta_d
    err[:, 3:] = np.remainder(err[:, 3:] + math.pi, 2.0 * math.pi) - math.pi
    return err


def blueprint(runs: Sequence[str]) -> Any:
    """The default layout: the 3D view beside the paper's figure groups, every run overlaid."""
    import rerun as rr
    import rerun.blueprint as rrb

    def series(name: str, *children: str) -> Any:
        parts = children or ("",)
        contents = [f"/{r}/{name}{'/' + c if c else ''}" for r in runs for c in parts]
        return rrb.TimeSeriesView(name=name, origin="/", contents=contents)

    whole_path = [rr.VisibleTimeRange(TIMELINE, start=rr.TimeRangeBoundary.infinite(),
                                      end=rr.TimeRangeBoundary.cursor_relative())]  # fmt: skip
    world = rrb.Spatial3DView(name="3D (NED)", origin="/",
                              contents=[f"/{r}/world/**" for r in runs],
                              time_ranges=whole_path)  # fmt: skip
    graphs = rrb.Tabs(
        rrb.Vertical(series("errors"), series("disturbance"), name="errors (Fig. 5, 9-12)"),
        rrb.Grid(*[series(f"velocity/{v}") for v, _ in VELOCITIES], name="velocities (Fig. 6)"),
        rrb.Grid(*[series(f"actuators/{a}") for a, _ in ACTUATORS], name="inputs (Fig. 7, 13)"),
        rrb.Vertical(series("sliding"), series("adaptive"), name="sliding, adaptive (Fig. 14-15)"),
    )
    events = rrb.TextLogView(name="events", origin="/", contents=[f"/{r}/events" for r in runs])
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(world, events, row_shares=[3, 1]), graphs),
        rrb.TimePanel(timeline=TIMELINE, play_state="following"),  # at the newest data
        collapse_panels=True,
    )


class RerunTap:
    """A rerun recording of one or more runs (module docstring)."""

    enabled = True

    def __init__(
        self,
        kind: str,
        arg: str,
        *,
        runs: Sequence[str],
        limits: dict[str, float],
        recording_id: str | None,
        log: Any,
        hz: float = 20.0,
    ) -> None:
        import rerun as rr

        self.rr, self.log, self.runs, self.hz = rr, log, tuple(runs), hz
        self.limits = limits
        self.rec = rr.RecordingStream("auv-stack", recording_id=recording_id or str(uuid.uuid4()))
        self.rec.set_log_time_enabled(False)  # only simulation time: runs repeat bit for bit
        bp = blueprint(self.runs)
        self.where = ""
        if kind == "save":
            path = Path(arg)
            path.parent.mkdir(parents=True, exist_ok=True)
            self.rec.save(path, default_blueprint=bp)
            self.where = str(path)
        elif kind == "connect":
            self.rec.connect_grpc(arg, default_blueprint=bp)
            self.where = arg
        elif kind == "spawn":
            # The viewer that ships with the SDK sits beside this interpreter.
            bindir = str(Path(sys.executable).parent)
            os.environ["PATH"] = bindir + os.pathsep + os.environ.get("PATH", "")
            self.rec.spawn(default_blueprint=bp)
            self.where = "a spawned viewer"
        else:  # serve: loopback only
            sink = rr.GrpcServerSink(bind_ip="127.0.0.1")
            self.rec.set_sinks(sink, default_blueprint=bp)
            self.where = str(sink.uri)
            print(f"rerun: serving on {self.where} (rerun --connect {self.where})",
                  file=log, flush=True)  # fmt: skip
        self._last: dict[str, FloatArray] = {}
        self._last_bin: dict[str, float] = {}
        self._static()

    def _static(self) -> None:
        rr, rec = self.rr, self.rec
        for run in self.runs:
            rec.log(f"/{run}/world", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)
            rec.log(f"/{run}/world/vehicle/hull", rr.Cylinders3D(
                lengths=[HULL_LENGTH_M], radii=[HULL_DIAMETER_M / 2.0],
                rotation_axis_angles=[rr.RotationAxisAngle(axis=[0, 1, 0], degrees=90.0)],
                colors=[[250, 200, 40]], fill_mode="solid"), static=True)  # fmt: skip
            rec.log(f"/{run}/errors", rr.SeriesLines(names=[f"{run} {n}" for n in DOF_ERRORS]),
                    static=True)  # fmt: skip
            for v, unit in VELOCITIES:
                names = [f"{run} {v} [{unit}]", f"{run} {v}_c [{unit}]"]
                rec.log(f"/{run}/velocity/{v}", rr.SeriesLines(names=names), static=True)
            for a, label in ACTUATORS:
                rec.log(f"/{run}/actuators/{a}", rr.SeriesLines(
                    names=[f"{run} {label}", "limit -", "limit +"]), static=True)  # fmt: skip
            rec.log(f"/{run}/sliding", rr.SeriesLines(names=[f"{run} {s}" for s, _ in SLIDING]),
                    static=True)  # fmt: skip
            rec.log(f"/{run}/adaptive", rr.SeriesLines(
                names=[f"{run} lam{i}" for i in range(3)]), static=True)  # fmt: skip
            rec.log(f"/{run}/disturbance", rr.SeriesLines(
                names=[f"{run} {d}" for d in DISTURBANCES]), static=True)  # fmt: skip

    def path(self, run: str, points: FloatArray) -> None:
        """The reference path (n, 3), static: once per path."""
        self.rec.log(f"/{run}/world/reference", self.rr.LineStrips3D(
            [np.asarray(points, dtype=np.float64)], colors=[[60, 200, 90]], radii=0.15),
            static=True)  # fmt: skip

    def rows(
        self,
        run: str,
        t: FloatArray,
        eta: FloatArray,
        eta_d: FloatArray,
        nu: FloatArray,
        out: FloatArray,
        tau_d: FloatArray | None = None,
    ) -> None:
        """One block of control periods: each entity with one send_columns.

        Only the first control period of each 1/``hz`` of simulated time is kept.
        """
        # The first period of each 1/hz bin (whatever the control rate), across blocks.
        bins = np.floor(t * self.hz + 1e-9)
        keep = np.empty(len(t), dtype=bool)
        keep[0] = bins[0] != self._last_bin.get(run)
        keep[1:] = bins[1:] != bins[:-1]
        self._last_bin[run] = float(bins[-1])
        if not np.any(keep):
            return
        t, eta, eta_d, nu, out = t[keep], eta[keep], eta_d[keep], nu[keep], out[keep]
        tau_d = None if tau_d is None else tau_d[keep]
        rr, rec = self.rr, self.rec
        idx = [rr.TimeColumn(TIMELINE, duration=np.asarray(t, dtype=np.float64))]
        send = rec.send_columns
        send(f"/{run}/world/vehicle", indexes=idx, columns=rr.Transform3D.columns(
            translation=eta[:, 0:3], quaternion=quaternions(eta[:, 3:6])))  # fmt: skip
        # The travelled path: this block's strip, joined to the end of the previous one.
        prev = self._last.get(run)
        strip = eta[:, 0:3] if prev is None else np.vstack([prev, eta[:, 0:3]])
        self._last[run] = eta[-1, 0:3].copy()
        rec.set_time(TIMELINE, duration=float(t[-1]))
        rec.log(f"/{run}/world/travelled",
                rr.LineStrips3D([strip], colors=[[230, 80, 60]], radii=0.1))  # fmt: skip
        finite = np.all(np.isfinite(eta_d), axis=1)
        if np.any(finite):
            err = wrapped_errors(eta[finite], eta_d[finite])
            e_idx = [rr.TimeColumn(TIMELINE, duration=np.asarray(t, dtype=np.float64)[finite])]
            send(f"/{run}/errors", indexes=e_idx, columns=rr.Scalars.columns(scalars=err))
        parts = OUTPUT.split(out)
        for i, (v, _) in enumerate(VELOCITIES):
            pair = np.column_stack([nu[:, i], parts["nu_c"][:, i]])
            send(f"/{run}/velocity/{v}", indexes=idx, columns=rr.Scalars.columns(scalars=pair))
        for i, (name, _) in enumerate(ACTUATORS):
            lim = self.limits.get(name, math.nan)
            vals = np.column_stack([parts["actuators"][:, i], np.full(len(t), -lim),
                                    np.full(len(t), lim)])  # fmt: skip
            send(f"/{run}/actuators/{name}", indexes=idx, columns=rr.Scalars.columns(scalars=vals))
        sliding = parts["sliding"][:, [k for _, k in SLIDING]]
        send(f"/{run}/sliding", indexes=idx, columns=rr.Scalars.columns(scalars=sliding))
        send(f"/{run}/adaptive", indexes=idx, columns=rr.Scalars.columns(scalars=parts["lam"]))
        if tau_d is not None:
            send(f"/{run}/disturbance", indexes=idx, columns=rr.Scalars.columns(scalars=tau_d))
        self._flush(wait=False)

    def disturbance(self, run: str, t: FloatArray, tau_d: FloatArray) -> None:
        """Ground truth known only after the fact (the simulator's log of a process run)."""
        idx = [self.rr.TimeColumn(TIMELINE, duration=np.asarray(t, dtype=np.float64))]
        self.rec.send_columns(f"/{run}/disturbance", indexes=idx,
                              columns=self.rr.Scalars.columns(scalars=tau_d))  # fmt: skip

    def event(self, run: str, t: float, text: str, level: str = "INFO") -> None:
        self.rec.set_time(TIMELINE, duration=float(t))
        self.rec.log(f"/{run}/events", self.rr.TextLog(text, level=level))

    def _flush(self, *, wait: bool) -> None:
        try:
            self.rec.flush(timeout_sec=FLUSH_TIMEOUT_S if wait else 0.0)
        except RuntimeError as exc:  # a slow or absent viewer: never hang the caller
            warnings.warn(f"rerun: {exc}", RuntimeWarning, stacklevel=2)

    def close(self) -> None:
        """Flush, bounded, and end the recording (the file gets its footer)."""
        self._flush(wait=True)
        try:
            self.rec.disconnect()
        except RuntimeError as exc:
            print(f"rerun: giving up on {self.where}: {exc}", file=self.log, flush=True)
