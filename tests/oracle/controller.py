"""The controller in numpy: outer loop, inner law and allocation, one call per control period.

The oracle of :class:`controller_service.controller.Controller`: the same interface
(``step``, ``step_into``, ``set_gains``, ``reset``) and the same output row, computed by the
modules beside this one as the equations read.
"""

from __future__ import annotations

import numpy as np

from auv_core import kernels
from auv_core.kinematics import FloatArray
from auv_core.trajectories import ReferenceSample
from auv_core.vehicle import VehicleParams
from controller_service.authority import authority
from controller_service.controller import OUTPUT, ControlOutput
from controller_service.gains import METHODS, Gains
from controller_service.parameters import needs_rebuild
from oracle.allocation import SERVO_CHANNELS, ServoModel, allocate
from oracle.guidance import OuterLoop
from oracle.laws import AFtFoNTSMC, Law, Method1Law, Method2Law, Method3Law
from oracle.remus import RemusAutopilot

# DOF row each actuator channel drives: thrust -> u, rudder -> r, x_G -> q, y_G -> p.
_CHANNEL_ROW = (0, 5, 4, 3)


def make_law(method: str, gains: Gains, dt: float) -> Law:
    """The inner-loop law by name: aftfontsmc, method1, method2, method3 ("remus" has none:
    :class:`~oracle.remus.RemusAutopilot` replaces the outer loop and the law)."""
    if method == "aftfontsmc":
        return AFtFoNTSMC(gains.fontsm, gains.reaching, gains.adaptive, dt)
    if method == "method1":
        return Method1Law(gains.method1, dt)
    if method == "method2":
        return Method2Law(gains.method2, dt)
    if method == "method3":
        return Method3Law(gains.method3, dt)
    raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")


def make_remus(gains: Gains, model: VehicleParams, dt: float) -> RemusAutopilot:
    """The REMUS-class autopilot inside the envelope the other methods' guidance keeps."""
    g = gains.guidance
    auth = authority(model, g, gains.allocation.speed_floor_m_s)
    return RemusAutopilot(gains.remus, model=model, dt=dt, u_min_m_s=g.u_min_m_s,
                          u_max_m_s=g.u_max_m_s, rate_max_rad_s=g.rate_max_rad_s,
                          pitch_rate_rad_s=auth.pitch_rate_rad_s,
                          theta_max_rad=auth.theta_max_rad)  # fmt: skip


class OracleController:
    """Dual-loop trajectory-tracking controller (paper Fig. 2) with a selectable inner law, or
    the REMUS-class autopilot (method "remus") in place of both loops."""

    def __init__(self, *, method: str, gains: Gains, model: VehicleParams, dt: float) -> None:
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
        self.method, self.gains, self.model, self.dt = method, gains, model, dt
        self.outer = self._outer_loop(gains)
        self.remus = make_remus(gains, model, dt) if method == "remus" else None
        self.law = make_law(method, gains, dt) if self.remus is None else None
        self.servos = ServoModel(model, dt)
        self._packed = kernels.pack_params(model)
        self._m = np.array(model.mass_matrix)
        self._m_inv = np.array(model.mass_matrix_inv)
        self._r_g = np.array(model.rigid_body.r_g_m)
        self.reset()

    def set_gains(self, gains: Gains) -> None:
        """New gains from the next step on, keeping the state (as Controller.set_gains).

        The outer loop and the law (or the REMUS autopilot) are rebuilt from the new gains and
        handed the old ones' ``state``: each declares there everything it carries from one
        period to the next (the integrals, the nu_c filter, the fractional operators, which
        depend on dt and alpha only). ValueError when :func:`needs_rebuild`.
        """
        if needs_rebuild(self.gains, gains):
            raise ValueError("fontsm.alpha or guidance.mode changed: build a new controller")
        outer = self._outer_loop(gains)
        outer.state = self.outer.state
        if self.remus is not None:
            remus = make_remus(gains, self.model, self.dt)
            remus.state = self.remus.state
            self.remus = remus
        elif self.law is not None:
            law = make_law(self.method, gains, self.dt)
            law.state = self.law.state
            self.law = law
        if not gains.guidance.anti_windup:
            self._frozen = np.zeros(6)  # else the last saturation mask would stay frozen for good
        self.outer, self.gains = outer, gains

    def _outer_loop(self, gains: Gains) -> OuterLoop:
        auth = authority(self.model, gains.guidance, gains.allocation.speed_floor_m_s)
        return OuterLoop(gains.kinematic, gains.guidance, self.dt, auth)

    def reset(self) -> None:
        self.outer.reset()
        if self.law is not None:
            self.law.reset()
        if self.remus is not None:
            self.remus.reset()
        self.servos.reset()
        self._frozen = np.zeros(6)

    def nominal_terms(self, eta: FloatArray, nu: FloatArray) -> FloatArray:
        """C(nu) nu + D(nu) nu + g(eta) of the nominal model (actuators centred). Shape (6,)."""
        f_crb, f_ca, f_d, f_g = np.empty(6), np.empty(6), np.empty(6), np.empty(6)
        kernels.coriolis_rigid_body_force(nu, self._packed, f_crb)
        kernels.coriolis_added_force(nu, self._packed, f_ca)
        kernels.damping_force(nu, self._packed, f_d)
        kernels.restoring(eta, self._r_g, self._packed, f_g)
        return f_crb + f_ca + f_d + f_g

    def step_into(
        self, ref: ReferenceSample, eta: FloatArray, nu: FloatArray, row: FloatArray
    ) -> None:
        """:meth:`step`, written into a flat output row laid out as OUTPUT."""
        out = self.step(ref, eta, nu)
        for name in OUTPUT:
            row[OUTPUT[name]] = getattr(out, name)

    def step(self, ref: ReferenceSample, eta: FloatArray, nu: FloatArray) -> ControlOutput:
        eta = np.asarray(eta, dtype=np.float64)
        nu = np.asarray(nu, dtype=np.float64)
        if self.remus is not None:
            rm = self.remus.step(ref, eta, nu, self._frozen)
            tau, nu_c, eta_tilde = rm.tau, rm.nu_c, rm.eta_tilde
            sliding, lam = np.zeros(6), np.zeros(3)
        else:
            if self.law is None:
                raise RuntimeError("a controller without a law")  # not reached: __init__
            g = self.outer.step(ref, eta, nu)
            e = nu - g.nu_c
            e[1:3] = 0.0  # sway and heave have no actuator
            base = self._m @ g.nu_c_dot + self.nominal_terms(eta, nu)
            out = self.law.step(e, nu, base, self._m, self._m_inv, self._frozen)
            tau, nu_c, eta_tilde, sliding, lam = out.tau, g.nu_c, g.eta_tilde, out.sliding, out.lam
        alloc = allocate(tau, eta, nu, self.model, self.gains.allocation.speed_floor_m_s)
        saturated = np.array(alloc.saturated, dtype=np.float64)
        rate_limited = self.servos.step(alloc.command)
        if self.gains.guidance.anti_windup:
            self._frozen = np.zeros(6)
            self._frozen[list(_CHANNEL_ROW)] = saturated
            if self.gains.guidance.anti_windup_rate:
                for channel, limited in zip(SERVO_CHANNELS, rate_limited, strict=True):
                    if limited:
                        self._frozen[_CHANNEL_ROW[channel]] = 1.0
        return ControlOutput(
            command=alloc.command,
            tau=tau,
            nu_c=nu_c,
            eta_tilde=eta_tilde,
            sliding=sliding,
            lam=lam,
            actuators=np.array([alloc.thrust_N, alloc.rudder_rad, alloc.dx_g_m, alloc.dy_g_m]),
            saturated=saturated,
        )
