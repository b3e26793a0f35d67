"""A PARAM_SET applied to the running controller: its gains, or a new controller when it must be.

:class:`LiveGains` is the one owner of the running controller and of its parameter table, and
its :meth:`LiveGains.apply` is the ``apply(id, value)`` the parameter protocol calls
(auv_core/link/param_protocol.py): a value the table refuses is VALUE_OUT_OF_RANGE (its range,
an integer for an integer parameter, the cross-checks), a change the running vehicle will not
take now is PERMISSION_DENIED. The single-threaded node handles ground messages between
states, so a change always lands between two control steps. The rebuild rule is
:func:`~controller_service.parameters.needs_rebuild`'s.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from auv_core.link.param_protocol import PERMISSION_DENIED, VALUE_OUT_OF_RANGE, Refusal
from auv_core.mission.planner import MissionLimits, mission_limits
from controller_service.autopilot import Autopilot
from controller_service.controller import make_controller
from controller_service.parameters import ParamError, ParamTable, needs_rebuild, write_gains_overlay


def limits_of(controller: Any) -> MissionLimits:
    """What a mission may ask: the vehicle file's [operating] table and GDN_UMAX now."""
    return mission_limits(controller.model, controller.gains.guidance.u_max_m_s)


class LiveGains:
    """The running controller and its parameter table.

    ``autopilot`` is told the new mission limits when GDN_UMAX changes and says whether the
    vehicle is armed; ``save_gains``, if given, is rewritten on every accepted change; ``say``
    reports each accepted change.
    """

    def __init__(
        self,
        controller: Any,
        *,
        autopilot: Autopilot,
        save_gains: Path | None,
        say: Callable[[str], None],
    ) -> None:
        self.controller = controller
        self.params = ParamTable.from_gains(controller.gains)
        self.autopilot = autopilot
        self.save_gains = save_gains
        self.say = say

    def apply(self, param_id: str, value: float) -> Refusal | None:
        """Take a new parameter value (None) or say why not; runs between control steps.

        Most gains go into the running law, keeping its memory; the fractional order and the
        guidance mode need a new controller, which only a disarmed vehicle may get.
        """
        old = self.params.gains
        try:
            new = self.params.set(param_id, value)
        except ParamError as exc:
            return Refusal(VALUE_OUT_OF_RANGE, str(exc))
        c = self.controller
        if needs_rebuild(old, new):
            if self.autopilot.armed:
                return Refusal(PERMISSION_DENIED, f"{param_id}: disarm to change it")
            self.controller = make_controller(method=c.method, gains=new, model=c.model, dt=c.dt)
        else:
            c.set_gains(new)
        self.params.gains = new
        self.say(f"{param_id} = {self.params.value(param_id):g}")
        if new.guidance.u_max_m_s != old.guidance.u_max_m_s:
            self.autopilot.set_limits(limits_of(self.controller))  # the fastest a mission may ask
        if self.save_gains is not None:
            write_gains_overlay(self.save_gains, new)
        return None
