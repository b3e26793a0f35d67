"""The one mode table: the vehicle's modes, how each travels on the wire, and its name.

Identity: HEARTBEAT type MAV_TYPE_SUBMARINE, autopilot MAV_AUTOPILOT_GENERIC (honest: this is
no PX4). The custom mode uses PX4's layout, because MAVSDK reads and sets the mode of every
autopilot that is not ArduPilot that way, and QGroundControl's generic firmware plugin shows it:

* HEARTBEAT ``custom_mode``: bits 16-23 the main mode, bits 24-31 the sub mode, with
  MAV_MODE_FLAG_CUSTOM_MODE_ENABLED in ``base_mode``;
* MAV_CMD_DO_SET_MODE: param1 with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 the main mode,
  param3 the sub mode.

Beside it, the MAVLink standard modes protocol (https://mavlink.io/en/services/standard_modes.html):
MAV_CMD_DO_SET_STANDARD_MODE, AVAILABLE_MODES (one per mode below that an operator may select)
and CURRENT_MODE, for QGroundControl and any station that reads them.

============  ===============  =================  ===========================================
mode          PX4 main.sub     standard mode      what the vehicle does
============  ===============  =================  ===========================================
manual/stop   MANUAL (1)       NON_STANDARD       the safe output: zero thrust, rudder and
                                                  masses centred (the mode at boot)
hold          AUTO.LOITER 4.3  NON_STANDARD       orbits where it is, at its depth
mission       AUTO.MISSION 4.4 MISSION            follows the mission from the current item
rtl           AUTO.RTL 4.5     SAFE_RECOVERY      back to home at its depth, then surfaces
surface       AUTO.LAND 4.6    LAND               climbs along its heading to the surface,
                                                  then the safe output
goto          AUTO.LOITER 4.3  NON_STANDARD       (DO_REPOSITION) to a point at a depth, then
                                                  orbits it; shown as hold, as PX4 shows a
                                                  reposition
============  ===============  =================  ===========================================

Hold is no standard mode: the standard ORBIT and POSITION_HOLD are manual modes, and a torpedo
cannot hover. This module knows no pymavlink (the wire's numbers are written here once, from
common.xml and PX4's ``px4_custom_mode.h``); auv_core/link packs them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum


class Mode(IntEnum):
    """The autopilot's modes (controller_service/autopilot.py); the values are internal."""

    MANUAL = 0
    HOLD = 1
    MISSION = 2
    RTL = 3
    SURFACE = 4
    GOTO = 5


# PX4's main modes and AUTO's sub modes (px4_custom_mode.h).
PX4_MANUAL, PX4_AUTO = 1, 4
PX4_AUTO_LOITER, PX4_AUTO_MISSION, PX4_AUTO_RTL, PX4_AUTO_LAND = 3, 4, 5, 6
# MAV_STANDARD_MODE values.
NON_STANDARD, SAFE_RECOVERY, STANDARD_MISSION, LAND = 0, 5, 6, 7
# MAV_MODE_FLAG values of HEARTBEAT.base_mode.
CUSTOM_MODE_ENABLED, AUTO_ENABLED, GUIDED_ENABLED, STABILIZE_ENABLED = 1, 4, 8, 16
MANUAL_INPUT_ENABLED, SAFETY_ARMED = 64, 128
# MAV_MODE_PROPERTY: a mode the vehicle enters itself (AVAILABLE_MODES.properties).
NOT_USER_SELECTABLE = 2


@dataclass(frozen=True)
class ModeSpec:
    """One row of the table: a mode, its PX4-layout numbers, its standard mode and names."""

    mode: Mode
    name: str  # what the operator types (auv-ground mode NAME)
    label: str  # what a station shows (AVAILABLE_MODES.mode_name, auv-ground status)
    main: int  # PX4 main mode
    sub: int  # PX4 sub mode (0: none)
    standard: int  # MAV_STANDARD_MODE
    flags: int  # base_mode flags beside CUSTOM_MODE_ENABLED
    text: str  # one line for --help and the docs

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode in PX4's layout."""
        return (self.main << 16) | (self.sub << 24)


_AUTO = AUTO_ENABLED | STABILIZE_ENABLED
_GUIDED = GUIDED_ENABLED | STABILIZE_ENABLED
TABLE: tuple[ModeSpec, ...] = (
    ModeSpec(Mode.MANUAL, "manual", "Manual", PX4_MANUAL, 0, NON_STANDARD, MANUAL_INPUT_ENABLED,
             "stop: the safe output (zero thrust, rudder and masses centred)"),
    ModeSpec(Mode.HOLD, "hold", "Hold", PX4_AUTO, PX4_AUTO_LOITER, NON_STANDARD, _GUIDED,
             "orbit where it is, at its depth (a mission paused keeps its progress)"),
    ModeSpec(Mode.MISSION, "mission", "Mission", PX4_AUTO, PX4_AUTO_MISSION, STANDARD_MISSION,
             _AUTO, "follow the mission from the current item (resumes after a pause)"),
    ModeSpec(Mode.RTL, "rtl", "Return", PX4_AUTO, PX4_AUTO_RTL, SAFE_RECOVERY, _AUTO,
             "return to home at its depth, then surface there"),
    ModeSpec(Mode.SURFACE, "surface", "Surface", PX4_AUTO, PX4_AUTO_LAND, LAND, _AUTO,
             "climb to the surface along its heading, then the safe output"),
    ModeSpec(Mode.GOTO, "goto", "Hold", PX4_AUTO, PX4_AUTO_LOITER, NON_STANDARD, _GUIDED,
             "(DO_REPOSITION) go to a point at a depth, then orbit it"),
)  # fmt: skip
SPECS = {s.mode: s for s in TABLE}
#: The modes an operator selects by name; ``stop`` is manual's other name. Goto needs a
#: point (DO_REPOSITION), so it is not among them.
SELECTABLE: tuple[ModeSpec, ...] = tuple(s for s in TABLE if s.mode != Mode.GOTO)
NAMES: dict[str, Mode] = {"manual": Mode.MANUAL, "stop": Mode.MANUAL,
                          **{s.name: s.mode for s in SELECTABLE}}  # fmt: skip


def spec(mode: Mode) -> ModeSpec:
    return SPECS[mode]


def mode_of_custom(custom_mode: int) -> Mode | None:
    """The (selectable) mode a HEARTBEAT.custom_mode shows; None if none."""
    return next((s.mode for s in SELECTABLE if s.custom_mode == custom_mode), None)


def shown_name(custom_mode: int) -> str:
    """What ``auv-ground status`` shows for a HEARTBEAT.custom_mode (``HOLD``; the number
    in hex when it is none of ours)."""
    mode = mode_of_custom(custom_mode)
    return spec(mode).name.upper() if mode is not None else f"{custom_mode:#x}"


def mode_of_px4(main: float, sub: float) -> Mode | None:
    """The mode DO_SET_MODE's param2 (main) and param3 (sub) select; None if none.

    Manual takes no sub mode (NaN or any value is ignored, as PX4 does); AUTO needs one.
    """
    if main == PX4_MANUAL:
        return Mode.MANUAL
    if main != PX4_AUTO or not math.isfinite(sub):
        return None
    return next((s.mode for s in SELECTABLE if s.main == PX4_AUTO and s.sub == sub), None)


def mode_of_standard(standard: float) -> Mode | None:
    """The mode MAV_CMD_DO_SET_STANDARD_MODE's param1 selects; None if none."""
    if standard == NON_STANDARD:
        return None
    return next((s.mode for s in SELECTABLE if s.standard == standard), None)


def px4_choices() -> str:
    """The DO_SET_MODE choices, for a refusal's text."""
    return ", ".join(f"{s.main}.{s.sub} {s.name}" if s.sub else f"{s.main} {s.name}"
                     for s in SELECTABLE)  # fmt: skip


def help_text() -> str:
    """One line per selectable mode, for ``auv-ground mode --help``."""
    lines = [f"  {s.name:<8} {s.text}" for s in SELECTABLE]
    return "\n".join([lines[0], "  stop     = manual", *lines[1:]])
