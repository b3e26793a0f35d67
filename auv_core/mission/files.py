"""Mission files in three formats behind one entry point, and a mission described for a person.

:func:`read_mission` and :func:`write_mission` pick the format from the suffix: ``.toml`` (this
project's readable format, auv_core/mission/toml_file.py), ``.waypoints`` or ``.txt`` (QGC WPL
110, auv_core/mission/wpl_file.py) and ``.plan`` (QGroundControl's JSON plan,
auv_core/mission/plan_file.py). Every error is a :class:`MissionFileError` naming the file and
the key or line at fault. Writes are atomic (auv_core/files.py).

:func:`describe_mission` lists the items and the length and duration of their path: what
``auv-ground mission show`` prints. The duration is the one the controller plans, by the same
function (auv_core/mission/planner.py, ``plan_mission``); nothing here re-derives the path.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from auv_core.mission.errors import MissionError, MissionFileError, MissionRefused
from auv_core.mission.items import POSITIONAL_COMMANDS, Command, Frame, MissionItem, xy_of_int
from auv_core.mission.plan_file import read_plan, write_plan
from auv_core.mission.planner import (
    DEFAULT_HOME,
    NO_LIMITS,
    Home,
    MissionLimits,
    item_position,
    plan_mission,
)
from auv_core.mission.toml_file import read_toml, write_toml
from auv_core.mission.wpl_file import read_wpl, write_wpl


def _name(command: int) -> str | int:
    """A command as the listing shows it: its MAV_CMD name without NAV_ or DO_ (WAYPOINT)."""
    try:
        return Command(command).name.split("_", 1)[1]
    except ValueError:
        return command


def _kind(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix == ".toml":
        return "toml"
    if suffix in (".waypoints", ".txt"):
        return "wpl"
    if suffix == ".plan":
        return "plan"
    raise MissionFileError(f"{path}: unknown mission file type {suffix or '(no suffix)'!r}: "
                           "use .toml, .waypoints (or .txt) or .plan")  # fmt: skip


def read_mission(path: str | os.PathLike[str]) -> list[MissionItem]:
    """The items of a mission file, whichever its format (by suffix)."""
    p = Path(path)
    kind = _kind(p)
    if kind == "toml":
        return read_toml(p)
    if kind == "plan":
        return read_plan(p)
    return read_wpl(p)


def write_mission(path: str | os.PathLike[str], items: list[MissionItem], *,
                  home: tuple[float, float, float] | None = None) -> None:  # fmt: skip
    """Write ``items`` in the format of the suffix, atomically; ``home`` is for ``.plan`` only."""
    p = Path(path)
    kind = _kind(p)
    if home is not None and kind != "plan":
        raise MissionFileError(f"{p}: a planned home position is written to .plan files only")
    if kind == "toml":
        write_toml(p, items)
    elif kind == "plan":
        write_plan(p, items, home)
    else:
        write_wpl(p, items)


def _listing(items: Sequence[MissionItem]) -> str:
    out = [f"{len(items)} items"]
    for it in items:
        x, y = xy_of_int(it.x, it.frame), xy_of_int(it.y, it.frame)
        name = _name(it.command)
        out.append(f"  {it.seq:4d} {name:<13} frame {it.frame} x {x:.7g} y {y:.7g} "
                   f"z {it.z:.4g}  p1 {it.param1:g} p2 {it.param2:g}")  # fmt: skip
    return "\n".join(out)


def describe_mission(
    items: Sequence[MissionItem], *, limits: MissionLimits = NO_LIMITS, home: Home | None = None
) -> str:
    """The items, then the length and duration of the mission's path as the controller plans
    it (:func:`~auv_core.mission.planner.plan_mission`, the one planner).

    ``limits``: the vehicle's, where they are known (its [operating] table and GDN_UMAX: the
    turn radius sets the corner blends, and a mission beyond them is reported as refused).
    ``home``: the vehicle's home, without which a global-frame mission is listed only (a local
    one does not depend on it).
    """
    out = [_listing(items)]
    nav = [it for it in items if it.command in POSITIONAL_COMMANDS]
    if not nav:
        return out[0]
    local = all(it.frame == Frame.LOCAL_NED for it in nav)
    if not local and home is None:
        out.append("path: global-frame waypoints (length and duration need the vehicle's home)")
        return "\n".join(out)
    origin = DEFAULT_HOME if home is None else home
    try:
        p = [item_position(it, origin) for it in nav]
    except MissionError as exc:
        out.append(f"path: not known ({exc})")
        return "\n".join(out)
    length = sum(math.dist(a, b) for a, b in itertools.pairwise(p))
    out.append(f"path: {length:.1f} m of straight legs through {len(nav)} "
               f"{'local ' if local else ''}points")  # fmt: skip
    try:
        plan = plan_mission(items, origin, limits=limits)
    except MissionRefused as exc:
        out.append(f"refused: the vehicle would not take it ({exc})")
    except MissionError as exc:
        out.append(f"duration: not known ({exc})")
    else:
        loops = plan.path.loop_s
        wait = float(sum(plan.path.dwell_s) + sum(loops[np.isfinite(loops)]))
        extra = f", {wait:.0f} s of it loitering" if wait else ""
        if math.isinf(plan.duration_s):
            out.append(f"duration: none: it orbits item {plan.stops_at} until the operator "
                       f"moves on ({plan.path.length_m:.1f} m to it with its turns"
                       f"{extra})")  # fmt: skip
        else:
            out.append(f"duration: {plan.duration_s:.1f} s along the path "
                       f"({plan.path.length_m:.1f} m with its turns) at the leg "
                       f"speeds{extra}")  # fmt: skip
        out += [f"warning: {text}" for text in plan.warnings]
    return "\n".join(out)
