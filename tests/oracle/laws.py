"""Inner-loop control laws: AFtFoNTSMC (paper eq. 31, 40-43) and the baselines of Section 4.2.

The numpy oracle of the laws in :mod:`controller_service.controller`.

Every law sees the velocity error e = nu - nu_c (6,) and the nominal-model terms
``base = M nu_c_dot + C(nu) nu + D(nu) nu + g(eta)`` and returns the generalized force tau (6,)
and its sliding variable (6,). Rows v and w of e are zero (no actuator there), so their sliding
variables stay zero. ``frozen`` marks the rows whose actuator saturated on the previous period
(or, with ``guidance.anti_windup_rate``, ran at its rate limit): the laws stop integrating
those rows' errors (anti-windup), which is what kept the rudder from being held hard over
after the error changed sign in the design prototype.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from auv_core.fractional import FastFractional
from auv_core.kinematics import FloatArray
from controller_service.gains import Adaptive, Fontsm, Reaching
from controller_service.gains import Method1 as Method1Gains
from controller_service.gains import Method2 as Method2Gains
from controller_service.gains import Method3 as Method3Gains


def sig(x: FloatArray, k: float) -> FloatArray:
    """sig^k(x) = sign(x) |x|^k, elementwise; exactly 0 at 0 and never complex."""
    return np.sign(x) * np.abs(x) ** k


@dataclass(frozen=True)
class LawOutput:
    tau: FloatArray  # (6,) generalized force
    sliding: FloatArray  # (6,) sigma (AFtFoNTSMC) or S (baselines)
    lam: FloatArray  # (3,) adaptive estimates (zeros for the baselines)


class Law(Protocol):
    """An inner law; ``state`` is everything it carries from one period to the next."""

    name: str
    state: Any

    def reset(self) -> None: ...

    def step(
        self, e: FloatArray, nu: FloatArray, base: FloatArray, m: FloatArray, m_inv: FloatArray,
        frozen: FloatArray,
    ) -> LawOutput: ...  # fmt: skip


@dataclass(frozen=True)
class FractionalState:
    """AFtFoNTSMC's memory: the fractional operators of sigma and of the adaptive law."""

    d_alpha: FastFractional  # D^a e, Caputo
    i_m: FastFractional  # D^(a-1) sig^(m1/m2)(e)
    i_p: FastFractional  # D^(a-1) sig^(p1/p2)(e)
    i_lam: FastFractional  # D^(a-1) of the adaptive law's input


class AFtFoNTSMC:
    """Adaptive fixed-time fractional-order non-singular terminal sliding mode control.

    sigma = D^a e + X1 D^(a-1) sig^(m1/m2)(e) + X2 D^(a-1) sig^(p1/p2)(e)            (eq. 31)
    tau_eq = base - M (X1 sig^(m1/m2)(e) + X2 sig^(p1/p2)(e))                          (eq. 41)
    tau_sw = -(M^-1 sigma) / (||M^-1 sigma|| + delta_s) (lam0 + lam1 ||nu|| + lam2 ||nu||^2)
             - M (X3 sig^(z1/z2)(sigma) + X4 sig^(h1/h2)(sigma))                      (eq. 42)
    lam_k = lam_k(0) + D^(a-1) (phi_k ||M^-1 sigma|| ||nu||^k), input 0 while
            ||sigma|| <= dead_zone                                        (eq. 43, Remark 10)

    D^a acts on e - e(0) (Caputo); D^(a-1) needs no such care (RL and Caputo integrals agree).
    """

    name = "aftfontsmc"

    def __init__(self, fontsm: Fontsm, reaching: Reaching, adaptive: Adaptive, dt: float) -> None:
        self.f, self.r, self.a = fontsm, reaching, adaptive
        alpha = fontsm.alpha
        self.X1, self.X2 = np.array(fontsm.X1), np.array(fontsm.X2)
        self.X3, self.X4 = np.array(reaching.X3), np.array(reaching.X4)
        self.k_m, self.k_p = fontsm.m1 / fontsm.m2, fontsm.p1 / fontsm.p2
        self.k_z, self.k_h = reaching.z1 / reaching.z2, reaching.h1 / reaching.h2
        self.state = FractionalState(
            d_alpha=FastFractional(alpha, 6, dt, caputo=True),
            i_m=FastFractional(alpha - 1.0, 6, dt),
            i_p=FastFractional(alpha - 1.0, 6, dt),
            i_lam=FastFractional(alpha - 1.0, 3, dt),
        )
        self.phi = np.array(adaptive.phi)
        self.lam0 = np.array(adaptive.lam0)

    def reset(self) -> None:
        st = self.state
        for op in (st.d_alpha, st.i_m, st.i_p, st.i_lam):
            op.reset()

    def step(
        self, e: FloatArray, nu: FloatArray, base: FloatArray, m: FloatArray, m_inv: FloatArray,
        frozen: FloatArray,
    ) -> LawOutput:  # fmt: skip
        st = self.state
        s_m, s_p = sig(e, self.k_m), sig(e, self.k_p)
        live = 1.0 - frozen
        sigma = (
            st.d_alpha.step(e)
            + self.X1 * st.i_m.step(s_m * live)
            + self.X2 * st.i_p.step(s_p * live)
        )
        a = m_inv @ sigma
        a_norm = float(np.linalg.norm(a))
        speed = float(np.linalg.norm(nu))
        active = float(np.linalg.norm(sigma)) > self.a.dead_zone
        powers = np.array([1.0, speed, speed * speed])
        lam = self.lam0 + st.i_lam.step(self.phi * a_norm * powers * active)
        tau_eq = base - m @ (self.X1 * s_m + self.X2 * s_p)
        robust = -(a / (a_norm + self.r.delta_s)) * float(lam @ powers)
        reach = -m @ (self.X3 * sig(sigma, self.k_z) + self.X4 * sig(sigma, self.k_h))
        return LawOutput(tau=tau_eq + robust + reach, sliding=sigma, lam=lam)


class _Integrals:
    """Plain running integrals of the velocity error, frozen per row while saturated."""

    def __init__(self, n: int, dt: float) -> None:
        self.n, self.dt = n, dt
        self.reset()

    def reset(self) -> None:
        self.value = np.zeros((self.n, 6))

    def add(self, rates: FloatArray, frozen: FloatArray) -> FloatArray:
        self.value = self.value + rates * (1.0 - frozen) * self.dt
        return self.value


def switching(s: FloatArray, eps: float, l_s: float, phi: float) -> FloatArray:
    """eps sign(S) + l_s S (6,), or with a boundary layer phi > 0 eps sat(S / phi) + l_s S.

    sat(x) = clip(x, -1, 1) equals sign(x) for |x| >= 1 and is continuous, so inside |S| < phi
    the bang-bang of the printed laws becomes a gain eps / phi; phi = 0 is the paper's sign.
    """
    unit = np.sign(s) if phi == 0.0 else np.clip(s / phi, -1.0, 1.0)
    return eps * unit + l_s * s


class Method1Law:
    """Non-singular fixed-time surface (ref. [26]), as printed in Section 4.2:

    S = e + l4 int sig^(2 z1 - 1)(e) + l5 int sig^(2 z2 - 1)(e) + l6 int e
    tau = base - (l4 sig^(2 z1 - 1)(e) + l5 sig^(2 z2 - 1)(e) + l6 e) - eps sign(S) - l_s S
    (the printed "l5 e" read as l6 e); with scale_by_mass the bracket terms are multiplied by M;
    with boundary_layer phi > 0, sat(S / phi) replaces sign(S) (:func:`switching`).
    """

    name = "method1"

    def __init__(self, g: Method1Gains, dt: float) -> None:
        self.g = g
        self.l4, self.l5, self.l6 = np.array(g.l4), np.array(g.l5), np.array(g.l6)
        self.k1, self.k2 = 2.0 * g.z1 - 1.0, 2.0 * g.z2 - 1.0
        self.state = _Integrals(3, dt)

    def reset(self) -> None:
        self.state.reset()

    def step(
        self, e: FloatArray, nu: FloatArray, base: FloatArray, m: FloatArray, m_inv: FloatArray,
        frozen: FloatArray,
    ) -> LawOutput:  # fmt: skip
        rates = np.array([sig(e, self.k1), sig(e, self.k2), e])
        ints = self.state.add(rates, frozen)
        s = e + self.l4 * ints[0] + self.l5 * ints[1] + self.l6 * ints[2]
        shaping = self.l4 * rates[0] + self.l5 * rates[1] + self.l6 * rates[2]
        extra = shaping + switching(s, self.g.eps_s, self.g.l_s, self.g.boundary_layer)
        tau = base - (m @ extra if self.g.scale_by_mass else extra)
        return LawOutput(tau=tau, sliding=s, lam=np.zeros(3))


class Method2Law:
    """Finite-time integral SMC (ref. [13]), as printed in Section 4.2, with x = int e:

    S = x + l2 sig^(gamma1)(x) + l3 sig^(q1)(e)
    tau = base - M l3^-1 (1/q1) sig^(2 - q1)(e) (1 + l2 gamma1 |x|^(gamma1 - 1))
          - eps sign(S) - l_s S          (the switching terms times M with scale_by_mass;
                                          sat(S / phi) replaces sign(S) with boundary_layer phi > 0)
    """

    name = "method2"

    def __init__(self, g: Method2Gains, dt: float) -> None:
        self.g = g
        self.l2, self.l3 = np.array(g.l2), np.array(g.l3)
        self.state = _Integrals(1, dt)

    def reset(self) -> None:
        self.state.reset()

    def step(
        self, e: FloatArray, nu: FloatArray, base: FloatArray, m: FloatArray, m_inv: FloatArray,
        frozen: FloatArray,
    ) -> LawOutput:  # fmt: skip
        g = self.g
        x = self.state.add(e[None, :], frozen)[0]
        s = x + self.l2 * sig(x, g.gamma1) + self.l3 * sig(e, g.q1)
        shaping = (sig(e, 2.0 - g.q1) / (g.q1 * self.l3)) * (
            1.0 + self.l2 * g.gamma1 * np.abs(x) ** (g.gamma1 - 1.0)
        )
        switch = switching(s, g.eps_s, g.l_s, g.boundary_layer)
        tau = base - m @ shaping - (m @ switch if g.scale_by_mass else switch)
        return LawOutput(tau=tau, sliding=s, lam=np.zeros(3))


class Method3Law:
    """Robust integral SMC (ref. [5]), as printed in Section 4.2:

    S = e + l1 int e,  tau = base - l1 e - eps sign(S) - l_s S   (times M with scale_by_mass;
    sat(S / phi) replaces sign(S) with boundary_layer phi > 0)
    """

    name = "method3"

    def __init__(self, g: Method3Gains, dt: float) -> None:
        self.g = g
        self.l1 = np.array(g.l1)
        self.state = _Integrals(1, dt)

    def reset(self) -> None:
        self.state.reset()

    def step(
        self, e: FloatArray, nu: FloatArray, base: FloatArray, m: FloatArray, m_inv: FloatArray,
        frozen: FloatArray,
    ) -> LawOutput:  # fmt: skip
        g = self.g
        x = self.state.add(e[None, :], frozen)[0]
        s = e + self.l1 * x
        extra = self.l1 * e + switching(s, g.eps_s, g.l_s, g.boundary_layer)
        tau = base - (m @ extra if g.scale_by_mass else extra)
        return LawOutput(tau=tau, sliding=s, lam=np.zeros(3))
