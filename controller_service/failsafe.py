"""The low-battery failsafe: what the battery's remaining energy asks of the autopilot.

The simulator's battery monitor reports the remaining share of the pack's energy
(BATTERY_STATUS); :class:`BatteryFailsafe` judges each report against the BAT_LOW_THR and
BAT_CRIT_THR parameters (gains.py ``[battery]``, defaults 20 % and 7 %) and returns what is
newly due, once per level: below the low level, return to launch; below the critical level,
surface. Each level acts once and then stays latched for the simulator session (a battery
that reads higher again, from noise or a recovering voltage, does not re-arm it, so it can
never fight the operator who takes the vehicle back); a new simulator session (a new battery)
releases it. It also gives the MAV_BATTERY_CHARGE_STATE shown in BATTERY_STATUS. A pure state
machine: the node carries the actions out and reports them.
"""

from __future__ import annotations

from dataclasses import dataclass

from auv_core.link.codec import CHARGE_CRITICAL, CHARGE_LOW, CHARGE_OK


@dataclass(frozen=True)
class ReturnToLaunch:
    why: str


@dataclass(frozen=True)
class Surface:
    why: str


FailsafeAction = ReturnToLaunch | Surface


class BatteryFailsafe:
    """Judges the remaining energy (0..1) against the low and critical levels (0..1)."""

    def __init__(self) -> None:
        self.tripped: set[type] = set()

    def judge(
        self, remaining: float, *, low: float, critical: float
    ) -> tuple[int, list[FailsafeAction]]:
        """The charge state of ``remaining`` and the actions newly due (module docstring)."""
        pct = f"{remaining * 100.0:.0f} %"
        due: list[FailsafeAction] = []
        if remaining < critical and Surface not in self.tripped:
            self.tripped |= {Surface, ReturnToLaunch}  # surfacing supersedes the return
            due.append(Surface(f"battery critical: {pct}"))
        elif remaining < low and ReturnToLaunch not in self.tripped:
            self.tripped.add(ReturnToLaunch)
            due.append(ReturnToLaunch(f"battery low: {pct}"))
        state = CHARGE_CRITICAL if remaining < critical else CHARGE_LOW if remaining < low \
            else CHARGE_OK  # fmt: skip
        return state, due

    def reset(self) -> None:
        """A new battery (a new simulator session): every level armed again."""
        self.tripped.clear()
