"""The controller: outer loop, inner law and allocation, one compiled call per control period.

Pure of I/O: the node that owns the sockets and the clock calls :meth:`Controller.step_into`
(or :meth:`Controller.step`) with the measured eta, nu and the reference sample, and gets the
normalized actuator command and a diagnostics record (for telemetry) back, as one flat row laid
out by :data:`OUTPUT`. Each part is a numba kernel below; the tests hold every one of them to a
plain numpy oracle written as the equations (``tests/oracle/``).

**Outer loop** (paper eq. 26-28; docs/paper_notes.md, section 3), :func:`_outer_velocity`: the
integral sliding law S = e + kappa_eta int(e), correction = -kappa_eta e - kappa_s S -
rho_s tanh(S / Omega_s), applied to the position gives a commanded NED velocity
v_c = p_d_dot + correction (at most ``max_correction``); the vehicle is pointed along it
(psi_c = atan2(v_E, v_N), theta_c = -atan2(v_D, |v_NE|), with their exact rates from the
derivative of v_c) with surge u_c = |v_c|, and the same law on the attitude error against that
attitude gives p_c, q_c, r_c. An underactuated torpedo removes sway and heave errors so: by
steering its velocity vector. Its commands stay inside what the actuators can deliver
(:mod:`controller_service.authority`): a glide slope on theta_c (the depth integral stops
there), theta_c rate-limited and q_c bounded to the shifter's pitch rate, each attitude row's
feedback bounded by :func:`rate_bound` (its integral stops while the bound binds), and the
rates by ``rate_max``. :func:`_outer_literal` is eq. 28 as printed (guidance mode
``literal``): nu_c = J(eta)^-1 (eta_d_dot - kappa_eta e - kappa_s S - rho_s tanh(S / Omega_s))
with the reference attitude and no bounds. Both hand nu_c_dot, a first-order filtered
difference of nu_c (zero on the first period; rows v, w zero), to the inner law.

**Inner laws**, on e = nu - nu_c (rows v, w zero: no actuator) and the nominal-model terms
base = M nu_c_dot + C(nu) nu + D(nu) nu + g(eta):

* AFtFoNTSMC (:func:`_aftfontsmc`):
  sigma = D^a e + X1 D^(a-1) sig^(m1/m2)(e) + X2 D^(a-1) sig^(p1/p2)(e)            (eq. 31)
  tau_eq = base - M (X1 sig^(m1/m2)(e) + X2 sig^(p1/p2)(e))                          (eq. 41)
  tau_sw = -(M^-1 sigma) / (||M^-1 sigma|| + delta_s) (lam0 + lam1 ||nu|| + lam2 ||nu||^2)
           - M (X3 sig^(z1/z2)(sigma) + X4 sig^(h1/h2)(sigma))                      (eq. 42)
  lam_k = lam_k(0) + D^(a-1) (phi_k ||M^-1 sigma|| ||nu||^k), input 0 while
          ||sigma|| <= dead_zone                                        (eq. 43, Remark 10)
  with sig^k(x) = sign(x) |x|^k; D^a acts on e - e(0) (Caputo).
* Method 1 (ref. [26]): S = e + l4 int sig^(2 z1 - 1)(e) + l5 int sig^(2 z2 - 1)(e) + l6 int e,
  tau = base - (l4 sig^(2 z1 - 1)(e) + l5 sig^(2 z2 - 1)(e) + l6 e) - eps sign(S) - l_s S
  (the printed "l5 e" read as l6 e).
* Method 2 (ref. [13]), x = int e: S = x + l2 sig^(gamma1)(x) + l3 sig^(q1)(e),
  tau = base - M l3^-1 (1/q1) sig^(2 - q1)(e) (1 + l2 gamma1 |x|^(gamma1 - 1)) - eps sign(S)
  - l_s S.
* Method 3 (ref. [5]): S = e + l1 int e, tau = base - l1 e - eps sign(S) - l_s S.

In the baselines ``scale_by_mass`` multiplies the bracket (Method 1, 3) or the switching terms
(Method 2) by M, and a boundary layer phi > 0 replaces sign(S) by sat(S / phi) =
clip(S / phi, -1, 1) (:func:`_switch_unit`). The rows of ``frozen``, whose actuator saturated on
the previous period (or ran at its rate limit, with ``anti_windup_rate``), stop integrating
(anti-windup): sigma's fractional integrals and the baselines' integrals alike.

**REMUS-class autopilot** (method ``remus``, docs/paper_notes.md section 9), :func:`_remus`:
PID loops in place of both loops, in the path frame at eta_d turned by the course
chi_p = atan2(v_E, v_N) of eta_d_dot: surge u_c = clip(|p_d_dot| + clip(-(k_x x_e +
k_ix int x_e), +-along_max), u_min, u_max), tau_u = M_uu (k_u (u_c - u) + k_iu int (u_c - u))
+ the nominal drag; heading by integral line of sight (Fossen 2021, ch. 12),
psi_d = chi_p - atan((y_e + kappa y_int) / Delta), y_int_dot = Delta y_e / (Delta^2 +
(y_e + kappa y_int)^2), r_c = clip(k_psi / k_r ssa(psi_d - psi), +-rate_max),
tau_r = M_rr (k_r (r_c - r) + k_ipsi int ssa(psi_d - psi)); depth to pitch,
theta_d = clip(-atan2(v_D, |v_NE|) + atan(k_z (z - z_d) + k_iz int (z - z_d)), +-theta_max),
q_c = clip(k_theta / k_q (theta_d - theta), +-q_max), tau_q = M_qq (k_q (q_c - q) +
k_itheta int (theta_d - theta)); roll tau_p = M_pp (-k_phi phi - k_p p). Each integral is
clamped to keep its term within its ``*_int_max`` (:func:`integral_bound`) and stops while its
channel is frozen, while the rate it feeds is at its bound, and (depth) at the glide slope.
Its row has sliding = lam = 0 and nu_c = [u_c, 0, 0, 0, q_c, r_c].

**Allocation** (:func:`_allocate`): tau = [X, ., ., K, M, N] to the four actuators by inverting
the plant's maps with the nominal parameters: pitch M = -W dx_G cos(theta) cos(phi), roll
K = W dy_G cos(theta) cos(phi) + K_T T, yaw N = -l_r Y_uud u|u| delta + W (dx_G cos(theta)
sin(phi) + dy_G sin(theta)), surge X = T + X_uudd u|u| delta^2 (a fixed point, a few sweeps);
the rudder's authority goes with u^2, taken at u >= the speed floor. Every channel is clipped
to its limit and says so; the servo model (:func:`controller_step`) follows the three servos
from the commands and tells the anti-windup when one runs at its rate limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from auv_core import kernels
from auv_core.fractional import FastFractional, soe_step
from auv_core.kinematics import FloatArray, rotation_nb_into
from auv_core.layout import Layout
from auv_core.trajectories import ReferenceSample, tangent_angles
from auv_core.vehicle import VehicleParams
from controller_service.authority import authority, servo_constants
from controller_service.gains import METHODS, Gains
from controller_service.gains import SECTIONS as GAINS_SECTIONS
from controller_service.parameters import needs_rebuild

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


def _declared_slots() -> tuple[tuple[str, str, str, int], ...]:
    """(section, field, slot, width) of every gain declared with ``slot=`` in gains.py.

    Those slots take the value as it is (a boolean as 0.0/1.0); a slot several declarations
    feed (the baselines' ``l_a``, ``b_eps``, ...) takes the running method's.
    """
    out = []
    for section, cls in GAINS_SECTIONS.items():
        for f in fields(cls):
            spec = f.metadata["param"]
            if spec.slot:
                out.append((section, f.name, spec.slot, f.metadata.get("n", 1)))
    return tuple(out)


DECLARED_SLOTS = _declared_slots()
#: Slots computed from several gains or from the vehicle model (:func:`pack_config` says how).
_DERIVED_SLOTS = (
    # outer loop (eq. 28), scaled by the guidance, and its envelope (authority.Authority)
    ("kappa_eta", 6), ("kappa_s", 6), ("rho_s", 6), ("literal", 1), ("theta_max", 1),
    ("glide_slope", 1), ("q_max", 1), ("pitch_accel", 1), ("pitch_jerk", 1),
    ("yaw_accel_per_u2", 1), ("yaw_jerk_per_u2", 1), ("dt", 1),
    # AFtFoNTSMC's exponent ratios (eq. 31, 40)
    ("k_m", 1), ("k_p", 1), ("k_z", 1), ("k_h", 1),
    # the clamps of the REMUS-class integrals (REMUS_INTEGRALS order)
    ("rm_int_limit", 6),
    # allocation and the servo model (authority.servo_constants rows)
    ("weight", 1), ("x_g_max", 1), ("y_g_max", 1),
    ("servo_scale", 3), ("servo_gain", 3), ("servo_reach", 3),
)  # fmt: skip
#: The configuration array: gains and limits as the kernels read them (6-vectors per DOF), the
#: declared slots first, then the derived ones (a name in both is an error of Layout).
CFG = Layout(
    tuple(dict.fromkeys((slot, width) for *_, slot, width in DECLARED_SLOTS)) + _DERIVED_SLOTS
)
C_KETA, C_KS, C_RHO, C_OM, C_ILIM = CFG.starts(
    "kappa_eta", "kappa_s", "rho_s", "omega_s", "integral_limit"
)
C_LITERAL, C_MAXCORR, C_UMIN, C_UMAX, C_RATEMAX, C_THETAMAX, C_GLIDE = CFG.starts(
    "literal", "max_correction", "u_min", "u_max", "rate_max", "theta_max", "glide_slope"
)
C_QMAX, C_ALPHA_TH, C_JERK_TH, C_ALPHA_PSI_U2, C_JERK_PSI_U2 = CFG.starts(
    "q_max", "pitch_accel", "pitch_jerk", "yaw_accel_per_u2", "yaw_jerk_per_u2"
)
C_FILTER, C_ANTIWINDUP, C_AW_RATE, C_DT = CFG.starts(
    "nu_c_dot_filter", "anti_windup", "anti_windup_rate", "dt"
)
C_X1, C_X2, C_X3, C_X4, C_PHI, C_LAM0 = CFG.starts("X1", "X2", "X3", "X4", "phi", "lam0")
C_KM, C_KP, C_KZ, C_KH, C_DELTA, C_DEADZONE = CFG.starts(
    "k_m", "k_p", "k_z", "k_h", "delta_s", "dead_zone"
)
C_L_A, C_L_B, C_L_C = CFG.starts("l_a", "l_b", "l_c")
C_B_K1, C_B_K2, C_B_EPS, C_B_LS, C_B_SCALE, C_B_PHI = CFG.starts(
    "b_k1", "b_k2", "b_eps", "b_l_s", "b_scale_by_mass", "b_boundary_layer"
)
C_RM_KX, C_RM_KIX, C_RM_XCMAX, C_RM_KU, C_RM_KIU = CFG.starts(
    "rm_k_x", "rm_k_ix", "rm_along_max", "rm_k_u", "rm_k_iu"
)
C_RM_DELTA, C_RM_KY, C_RM_KPSI, C_RM_KR, C_RM_KIPSI = CFG.starts(
    "rm_lookahead", "rm_k_y", "rm_k_psi", "rm_k_r", "rm_k_ipsi"
)
C_RM_KZ, C_RM_KIZ, C_RM_KTH, C_RM_KQ, C_RM_KITH = CFG.starts(
    "rm_k_z", "rm_k_iz", "rm_k_theta", "rm_k_q", "rm_k_itheta"
)
C_RM_KPHI, C_RM_KP, C_RM_ILIM = CFG.starts("rm_k_phi", "rm_k_p", "rm_int_limit")
C_FLOOR, C_W, C_XGMAX, C_YGMAX = CFG.starts("speed_floor", "weight", "x_g_max", "y_g_max")
C_SV_SCALE, C_SV_GAIN, C_SV_REACH = CFG.starts("servo_scale", "servo_gain", "servo_reach")

#: The outer loop's state row, and the servo model's positions (rudder, shifter, roll masses).
OUTER = Layout(
    (("integral", 6), ("prev_nu_c", 6), ("nu_c_dot", 6), ("started", 1), ("theta_c", 1),
     ("servo", 3))
)  # fmt: skip
S_INT, S_PREV, S_NUCD, S_STARTED, S_THC, S_SERVO = OUTER.starts(
    "integral", "prev_nu_c", "nu_c_dot", "started", "theta_c", "servo"
)

#: The REMUS autopilot's integrals, in its row of the integral state (``ControllerState``).
REMUS_INTEGRALS = Layout(
    (("along", 1), ("surge", 1), ("cross", 1), ("heading", 1), ("depth", 1), ("pitch", 1))
)
I_ALONG, I_SURGE, I_CROSS, I_HEADING, I_DEPTH, I_PITCH = REMUS_INTEGRALS.starts(
    *REMUS_INTEGRALS.names
)

#: One period's output row (``step_into``).
OUTPUT = Layout(
    (("command", 4), ("tau", 6), ("nu_c", 6), ("eta_tilde", 6), ("sliding", 6), ("lam", 3),
     ("actuators", 4), ("saturated", 4))
)  # fmt: skip
N_OUT = OUTPUT.size
# Slices of the row, for the kernels (numba freezes module-level slices as constants).
O_COMMAND, O_TAU, O_NU_C, O_ETA_TILDE, O_SLIDING, O_LAM, O_ACTUATORS, O_SATURATED = (
    OUTPUT[n] for n in OUTPUT.names
)

M_AFT, M_1, M_2, M_3, M_REMUS = (METHODS.index(m) for m in METHODS)

# Rows of the kernels' scratch array (N_WORK, 12): one vector each.
W_NU_C, W_NU_C_DOT, W_ETA_TILDE, W_E, W_BASE, W_TMP, W_TAU, W_SLIDING, W_SHAPING, W_LAM = range(10)
W_D_E, W_X_I, W_I_OUT, W_A, W_POWERS, W_X_L, W_L_OUT, W_REACH_IN, W_REACH, N_WORK = range(10, 20)


@dataclass(frozen=True)
class ControlOutput:
    """One period's command (4,) and what produced it (views of an :data:`OUTPUT` row)."""

    command: FloatArray  # normalized [thrust, rudder, x_G, y_G]
    tau: FloatArray  # (6,) generalized force asked of the allocation
    nu_c: FloatArray  # (6,)
    eta_tilde: FloatArray  # (6,) error against the commanded position and attitude
    sliding: FloatArray  # (6,) sigma (AFtFoNTSMC) or S (baselines); zero for remus
    lam: FloatArray  # (3,) adaptive estimates (zeros for the others)
    actuators: FloatArray  # (4,) thrust N, rudder rad, dx_G m, dy_G m
    saturated: FloatArray  # (4,) 1.0 where the channel saturated


def output_from_row(row: FloatArray) -> ControlOutput:
    """A ControlOutput viewing a flat output row (:data:`OUTPUT`)."""
    return ControlOutput(**OUTPUT.split(row))


def integral_bound(term_max: float, gain: float) -> float:
    """The clamp on an integral whose term gain * integral must stay within term_max."""
    return term_max / gain if gain > 0.0 else math.inf


def pack_config(method: str, gains: Gains, model: VehicleParams, dt: float) -> FloatArray:
    """Flatten the gains for ``method`` into the kernels' configuration array (:data:`CFG`)."""
    kin, gd = gains.kinematic, gains.guidance
    velocity = gd.mode == "velocity"
    # The velocity guidance slows the position loop; eq. 28 as printed takes the gains as given.
    scale = np.array([gd.position_gain_scale if velocity else 1.0] * 3 + [1.0] * 3)
    auth = authority(model, gd, gains.allocation.speed_floor_m_s)
    f, r = gains.fontsm, gains.reaching
    servo = servo_constants(model, dt)
    values: dict[str, Any] = {  # the declared slots: the running method's and the shared ones
        slot: float(value) if isinstance(value := getattr(getattr(gains, section), name), bool)
        else value
        for section, name, slot, _ in DECLARED_SLOTS
        if section == method or section not in METHODS
    }  # fmt: skip
    values.update({
        "kappa_eta": np.array(kin.kappa_eta) * scale, "kappa_s": np.array(kin.kappa_s) * scale,
        "rho_s": np.array(kin.rho_s) * scale, "literal": float(not velocity),
        "theta_max": auth.theta_max_rad,
        "glide_slope": float(auth.glide_slope), "q_max": auth.pitch_rate_rad_s,
        "pitch_accel": auth.pitch_accel_rad_s2, "pitch_jerk": auth.pitch_jerk_rad_s3,
        "yaw_accel_per_u2": auth.yaw_accel_per_u2, "yaw_jerk_per_u2": auth.yaw_jerk_per_u2,
        "dt": dt, "k_m": f.m1 / f.m2, "k_p": f.p1 / f.p2, "k_z": r.z1 / r.z2,
        "k_h": r.h1 / r.h2, "weight": model.rigid_body.weight_N,
        "x_g_max": model.x_g_max_m, "y_g_max": model.y_g_max_m,
        "servo_scale": servo[0], "servo_gain": servo[1], "servo_reach": servo[2],
    })  # fmt: skip
    if method == "method1":  # its exponents enter as 2 z - 1 (Method 2 declares its b_k1, b_k2)
        m1 = gains.method1
        values.update(b_k1=2.0 * m1.z1 - 1.0, b_k2=2.0 * m1.z2 - 1.0)
    elif method == "remus":
        rm = gains.remus
        bounds = {
            "along": integral_bound(rm.along_int_max_m_s, rm.k_ix),
            "surge": integral_bound(rm.surge_int_max_m_s2, rm.k_iu),
            "cross": integral_bound(rm.cross_int_max_m, rm.k_y),
            "heading": integral_bound(rm.heading_int_max_rad_s2, rm.k_ipsi),
            "depth": integral_bound(rm.depth_int_max, rm.k_iz),
            "pitch": integral_bound(rm.pitch_int_max_rad_s2, rm.k_itheta),
        }
        values["rm_int_limit"] = REMUS_INTEGRALS.pack(bounds)
    cfg = CFG.pack(values, default=0.0)  # a method's slots only: the others stay zero
    cfg.setflags(write=False)
    return cfg


# --- scalar helpers ---------------------------------------------------------------------------


@_jit
def _sig(x: float, k: float) -> float:
    """sig^k(x) = sign(x) |x|^k: exactly 0 at 0, never complex."""
    if x > 0.0:
        return x**k
    if x < 0.0:
        return -((-x) ** k)
    return 0.0


@_jit
def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@_jit
def _clip(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


@_jit
def _switch_unit(s: float, phi: float) -> float:
    """sign(s) for phi = 0, else sat(s / phi) = clip(s / phi, -1, 1)."""
    return _sign(s) if phi == 0.0 else _clip(s / phi, -1.0, 1.0)


@_jit
def _ssa(x: float) -> float:
    """Smallest signed angle: x wrapped into [-pi, pi)."""
    two_pi = 2.0 * math.pi
    y = (x + math.pi) - two_pi * math.floor((x + math.pi) / two_pi) - math.pi
    return -math.pi if y >= math.pi else y


@_jit
def stopping_rate(alpha: float, jerk: float, error: float) -> float:
    """The rate (rad/s) from which a stop at deceleration ``alpha`` ends within ``error`` (rad).

    The actuator's speed builds the deceleration up at ``jerk`` (rad/s^3) from zero and lets
    it down again, so a stop from rate q covers q^2 / (2 alpha) + q alpha / (2 jerk); inverted,
    q = sqrt(c^2 + 2 alpha |e|) - c with c = alpha^2 / (2 jerk) (exact for q >= alpha^2 / jerk;
    below, the stop never reaches alpha and is shorter than the bound assumes).
    """
    c = alpha * alpha / (2.0 * jerk)
    return math.sqrt(c * c + 2.0 * alpha * abs(error)) - c


@_jit
def rate_bound(alpha: float, jerk: float, gain: float, error: float) -> float:
    """The bound sqrt(q0^2 + q_stop^2) on what an attitude row's feedback asks (rad/s).

    q_stop is :func:`stopping_rate`; q0 = alpha / gain is the rate below which the row's
    small-signal law (gain k = kappa_eta + kappa_s + rho_s / Omega_s) never asks more than
    alpha: the bound leaves the linear loop and its integral alone near e = 0 and is the
    stopping rate for large errors.
    """
    q0 = alpha / gain
    q_stop = stopping_rate(alpha, jerk, error)
    return math.sqrt(q0 * q0 + q_stop * q_stop)


@_jit
def _matvec(m: FloatArray, x: FloatArray, out: FloatArray) -> None:
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc += m[i, j] * x[j]
        out[i] = acc


# --- outer loop -------------------------------------------------------------------------------


@_jit
def _outer_velocity(
    eta: FloatArray, nu: FloatArray, eta_d: FloatArray, eta_d_dot: FloatArray,
    p_ddot: FloatArray, cfg: FloatArray, st: FloatArray, nu_c: FloatArray,
    eta_tilde: FloatArray,
) -> None:  # fmt: skip
    """The ``velocity`` guidance (module docstring): nu_c (6,) and eta - eta_c (6,)."""
    dt = cfg[C_DT]
    sphi, cphi = math.sin(eta[3]), math.cos(eta[3])
    sth, cth = math.sin(eta[4]), math.cos(eta[4])
    r = np.empty((3, 3))
    rotation_nb_into(eta[3], eta[4], eta[5], r)

    # Position: integral sliding variable and a bounded velocity correction, with its exact rate.
    corr = np.empty(3)
    corr_dot = np.empty(3)
    depth_integral = st[S_INT + 2]
    for i in range(3):
        e_p = eta[i] - eta_d[i]
        eta_tilde[i] = e_p
        lim = cfg[C_ILIM + i]
        integ = _clip(st[S_INT + i] + e_p * dt, -lim, lim)
        st[S_INT + i] = integ
        k_eta, k_s, rho, om = cfg[C_KETA + i], cfg[C_KS + i], cfg[C_RHO + i], cfg[C_OM + i]
        s_p = e_p + k_eta * integ
        corr[i] = -k_eta * e_p - k_s * s_p - rho * math.tanh(s_p / om)
        p_dot = r[i, 0] * nu[0] + r[i, 1] * nu[1] + r[i, 2] * nu[2]
        e_p_dot = p_dot - eta_d_dot[i]
        int_dot = e_p if abs(integ) < lim else 0.0
        s_p_dot = e_p_dot + k_eta * int_dot
        ch = math.cosh(s_p / om)
        corr_dot[i] = -k_eta * e_p_dot - k_s * s_p_dot - rho * s_p_dot / om / (ch * ch)
    norm = math.sqrt(corr[0] ** 2 + corr[1] ** 2 + corr[2] ** 2)
    cmax = cfg[C_MAXCORR]
    if norm > cmax:
        dot = corr[0] * corr_dot[0] + corr[1] * corr_dot[1] + corr[2] * corr_dot[2]
        for i in range(3):
            corr_dot[i] = (cmax / norm) * (corr_dot[i] - corr[i] * dot / norm**2)
            corr[i] = corr[i] * (cmax / norm)
    vn, ve, vd = eta_d_dot[0] + corr[0], eta_d_dot[1] + corr[1], eta_d_dot[2] + corr[2]
    theta_c, psi_c, theta_c_dot, psi_c_dot = tangent_angles(
        vn, ve, vd, p_ddot[0] + corr_dot[0], p_ddot[1] + corr_dot[1], p_ddot[2] + corr_dot[2]
    )
    if abs(theta_c) > cfg[C_THETAMAX]:
        # Glide slope: a climb steeper than the shifter can hold is not commanded, and the
        # depth error that asks for it is not integrated meanwhile.
        theta_c = math.copysign(cfg[C_THETAMAX], theta_c)
        theta_c_dot = 0.0
        if cfg[C_GLIDE] > 0.0:
            st[S_INT + 2] = depth_integral
    q_max = cfg[C_QMAX]
    if q_max > 0.0:  # theta_c moves at most q_max from the last period's; its rate too
        theta_c_dot = _clip(theta_c_dot, -q_max, q_max)
        previous = st[S_THC]
        if st[S_STARTED] > 0.0 and abs(theta_c - previous) > q_max * dt:
            step = math.copysign(q_max * dt, theta_c - previous)
            theta_c, theta_c_dot = previous + step, math.copysign(q_max, step)
    st[S_THC] = theta_c
    u_c = _clip(math.sqrt(vn * vn + ve * ve + vd * vd), cfg[C_UMIN], cfg[C_UMAX])

    # Attitude: the same law against the commanded attitude, each rate bounded by what the
    # actuator's authority can stop (rate_bound); the row's integral stops while it binds.
    e_a0, e_a1, e_a2 = eta[3], eta[4] - theta_c, _ssa(eta[5] - psi_c)
    eta_tilde[3], eta_tilde[4], eta_tilde[5] = e_a0, e_a1, e_a2
    rate = np.empty(3)
    ref_rate = (0.0, theta_c_dot, psi_c_dot)
    u_eff = max(nu[0], cfg[C_FLOOR])
    alphas = (0.0, cfg[C_ALPHA_TH], cfg[C_ALPHA_PSI_U2] * u_eff * u_eff)
    jerks = (0.0, cfg[C_JERK_TH], cfg[C_JERK_PSI_U2] * u_eff * u_eff)
    for j in range(3):
        i = 3 + j
        lim = cfg[C_ILIM + i]
        previous = st[S_INT + i]
        integ = _clip(previous + eta_tilde[i] * dt, -lim, lim)
        st[S_INT + i] = integ
        k_eta, k_s, rho, om = cfg[C_KETA + i], cfg[C_KS + i], cfg[C_RHO + i], cfg[C_OM + i]
        s_a = eta_tilde[i] + k_eta * integ
        feedback = -k_eta * eta_tilde[i] - k_s * s_a - rho * math.tanh(s_a / om)
        alpha = alphas[j]
        if alpha > 0.0:
            bound = rate_bound(alpha, jerks[j], k_eta + k_s + rho / om, eta_tilde[i])
            if abs(feedback) > bound:
                feedback = math.copysign(bound, feedback)
                st[S_INT + i] = previous
        rate[j] = ref_rate[j] + feedback
    rmax = cfg[C_RATEMAX]
    qmax = q_max if q_max > 0.0 else rmax
    nu_c[0], nu_c[1], nu_c[2] = u_c, nu[1], nu[2]
    # [p, q, r] = J_2(eta)^-1 [phi_dot, theta_dot, psi_dot], bounded.
    nu_c[3] = _clip(rate[0] - sth * rate[2], -rmax, rmax)
    nu_c[4] = _clip(cphi * rate[1] + cth * sphi * rate[2], -qmax, qmax)
    nu_c[5] = _clip(-sphi * rate[1] + cth * cphi * rate[2], -rmax, rmax)


@_jit
def _outer_literal(
    eta: FloatArray, eta_d: FloatArray, eta_d_dot: FloatArray, cfg: FloatArray, st: FloatArray,
    nu_c: FloatArray, eta_tilde: FloatArray,
) -> None:  # fmt: skip
    """Eq. 28 as printed (guidance ``literal``): nu_c = J(eta)^-1 rate, no bounds, no clamp."""
    dt = cfg[C_DT]
    rate = np.empty(6)
    for i in range(6):
        e = eta[i] - eta_d[i]
        eta_tilde[i] = _ssa(e) if i >= 3 else e
        st[S_INT + i] += eta_tilde[i] * dt
        k_eta, k_s, rho, om = cfg[C_KETA + i], cfg[C_KS + i], cfg[C_RHO + i], cfg[C_OM + i]
        s = eta_tilde[i] + k_eta * st[S_INT + i]
        rate[i] = eta_d_dot[i] - k_eta * eta_tilde[i] - k_s * s - rho * math.tanh(s / om)
    r = np.empty((3, 3))
    rotation_nb_into(eta[3], eta[4], eta[5], r)
    for i in range(3):  # R_nb^T v
        nu_c[i] = r[0, i] * rate[0] + r[1, i] * rate[1] + r[2, i] * rate[2]
    sphi, cphi = math.sin(eta[3]), math.cos(eta[3])
    sth, cth = math.sin(eta[4]), math.cos(eta[4])
    nu_c[3] = rate[3] - sth * rate[5]
    nu_c[4] = cphi * rate[4] + cth * sphi * rate[5]
    nu_c[5] = -sphi * rate[4] + cth * cphi * rate[5]


@_jit
def _nu_c_rate(nu_c: FloatArray, cfg: FloatArray, st: FloatArray, nu_c_dot: FloatArray) -> None:
    """nu_c_dot: the first-order filtered difference of nu_c (zero on the first period), rows
    v and w zero (the inner law does not track them)."""
    dt = cfg[C_DT]
    a = dt / (cfg[C_FILTER] + dt)
    started = st[S_STARTED] > 0.0
    for i in range(6):
        raw = (nu_c[i] - st[S_PREV + i]) / dt if started else 0.0
        st[S_NUCD + i] = st[S_NUCD + i] + a * (raw - st[S_NUCD + i])
        st[S_PREV + i] = nu_c[i]
        nu_c_dot[i] = st[S_NUCD + i]
    nu_c_dot[1] = 0.0
    nu_c_dot[2] = 0.0
    st[S_STARTED] = 1.0


# --- inner laws -------------------------------------------------------------------------------


@_jit
def _aftfontsmc(
    e: FloatArray, nu: FloatArray, base: FloatArray, m: FloatArray, m_inv: FloatArray,
    frozen: FloatArray, cfg: FloatArray, op_a: tuple[Any, ...], op_i: tuple[Any, ...],
    op_l: tuple[Any, ...], work: FloatArray,
) -> None:  # fmt: skip
    """AFtFoNTSMC, eq. 31 and 40-43 (module docstring): tau, sigma and lam into ``work``."""
    tau, sliding, shaping = work[W_TAU, :6], work[W_SLIDING, :6], work[W_SHAPING, :6]
    lam, tmp, d_e = work[W_LAM, :3], work[W_TMP, :6], work[W_D_E, :6]
    soe_step(e, op_a[0], op_a[1], op_a[2], op_a[3], True, op_a[4], op_a[5], op_a[6],
             op_a[7], op_a[8][0], d_e)  # fmt: skip
    x_i = work[W_X_I]  # sig^(m1/m2)(e) in 0:6, sig^(p1/p2)(e) in 6:12, frozen rows zero
    for i in range(6):
        live = 1.0 - frozen[i]
        x_i[i] = _sig(e[i], cfg[C_KM]) * live
        x_i[6 + i] = _sig(e[i], cfg[C_KP]) * live
    i_out = work[W_I_OUT]
    soe_step(x_i, op_i[0], op_i[1], op_i[2], op_i[3], False, op_i[4], op_i[5], op_i[6],
             op_i[7], op_i[8][0], i_out)  # fmt: skip
    sig_norm2 = 0.0
    for i in range(6):
        sliding[i] = d_e[i] + cfg[C_X1 + i] * i_out[i] + cfg[C_X2 + i] * i_out[6 + i]
        sig_norm2 += sliding[i] * sliding[i]
    a = work[W_A, :6]
    _matvec(m_inv, sliding, a)
    a_norm = 0.0
    speed = 0.0
    for i in range(6):
        a_norm += a[i] * a[i]
        speed += nu[i] * nu[i]
    a_norm = math.sqrt(a_norm)
    speed = math.sqrt(speed)
    active = 1.0 if math.sqrt(sig_norm2) > cfg[C_DEADZONE] else 0.0
    powers = work[W_POWERS, :3]
    powers[0], powers[1], powers[2] = 1.0, speed, speed * speed
    x_l = work[W_X_L, :3]
    for k in range(3):
        x_l[k] = cfg[C_PHI + k] * a_norm * powers[k] * active
    l_out = work[W_L_OUT, :3]
    soe_step(x_l, op_l[0], op_l[1], op_l[2], op_l[3], False, op_l[4], op_l[5], op_l[6],
             op_l[7], op_l[8][0], l_out)  # fmt: skip
    lam_sum = 0.0
    for k in range(3):
        lam[k] = cfg[C_LAM0 + k] + l_out[k]
        lam_sum += lam[k] * powers[k]
    for i in range(6):
        shaping[i] = cfg[C_X1 + i] * _sig(e[i], cfg[C_KM]) + cfg[C_X2 + i] * _sig(e[i], cfg[C_KP])
    _matvec(m, shaping, tmp)
    reach_in = work[W_REACH_IN, :6]
    for i in range(6):
        reach_in[i] = cfg[C_X3 + i] * _sig(sliding[i], cfg[C_KZ]) + cfg[C_X4 + i] * _sig(
            sliding[i], cfg[C_KH]
        )
    reach = work[W_REACH, :6]
    _matvec(m, reach_in, reach)
    for i in range(6):
        tau[i] = base[i] - tmp[i] - (a[i] / (a_norm + cfg[C_DELTA])) * lam_sum - reach[i]


@_jit
def _baseline(
    method: int, e: FloatArray, base: FloatArray, m: FloatArray, frozen: FloatArray,
    cfg: FloatArray, ints: FloatArray, work: FloatArray,
) -> None:  # fmt: skip
    """Methods 1-3 of Section 4.2 (module docstring): tau and S into ``work``; the integrals,
    forward Euler on the control period, in ``ints`` (3, 6)."""
    tau, sliding, shaping = work[W_TAU, :6], work[W_SLIDING, :6], work[W_SHAPING, :6]
    tmp = work[W_TMP, :6]
    dt = cfg[C_DT]
    extra = work[W_D_E, :6]
    for i in range(6):
        live = 1.0 - frozen[i]
        if method == M_1:
            r0, r1 = _sig(e[i], cfg[C_B_K1]), _sig(e[i], cfg[C_B_K2])
            ints[0, i] += r0 * live * dt
            ints[1, i] += r1 * live * dt
            ints[2, i] += e[i] * live * dt
            s = e[i] + cfg[C_L_A + i] * ints[0, i] + cfg[C_L_B + i] * ints[1, i]
            s += cfg[C_L_C + i] * ints[2, i]
            shaping[i] = cfg[C_L_A + i] * r0 + cfg[C_L_B + i] * r1 + cfg[C_L_C + i] * e[i]
            extra[i] = shaping[i] + cfg[C_B_EPS] * _switch_unit(s, cfg[C_B_PHI]) + cfg[C_B_LS] * s
        elif method == M_2:
            ints[0, i] += e[i] * live * dt
            x = ints[0, i]
            g1, q1 = cfg[C_B_K1], cfg[C_B_K2]
            s = x + cfg[C_L_A + i] * _sig(x, g1) + cfg[C_L_B + i] * _sig(e[i], q1)
            shaping[i] = (_sig(e[i], 2.0 - q1) / (q1 * cfg[C_L_B + i])) * (
                1.0 + cfg[C_L_A + i] * g1 * abs(x) ** (g1 - 1.0)
            )
            extra[i] = cfg[C_B_EPS] * _switch_unit(s, cfg[C_B_PHI]) + cfg[C_B_LS] * s
        else:
            ints[0, i] += e[i] * live * dt
            s = e[i] + cfg[C_L_A + i] * ints[0, i]
            extra[i] = (
                cfg[C_L_A + i] * e[i]
                + cfg[C_B_EPS] * _switch_unit(s, cfg[C_B_PHI])
                + cfg[C_B_LS] * s
            )
        sliding[i] = s
    if method == M_2:
        _matvec(m, shaping, tmp)
        for i in range(6):
            base[i] -= tmp[i]
    if cfg[C_B_SCALE] > 0.0:
        _matvec(m, extra, tmp)
    else:
        tmp[:] = extra
    for i in range(6):
        tau[i] = base[i] - tmp[i]


@_jit
def _inner(
    method: int, eta: FloatArray, nu: FloatArray, eta_d: FloatArray, eta_d_dot: FloatArray,
    p_ddot: FloatArray, cfg: FloatArray, p: FloatArray, m: FloatArray, m_inv: FloatArray,
    r_g: FloatArray, outer: FloatArray, frozen: FloatArray, ints: FloatArray,
    op_a: tuple[Any, ...], op_i: tuple[Any, ...], op_l: tuple[Any, ...], work: FloatArray,
) -> None:  # fmt: skip
    """The outer loop and the inner law of the four methods of the paper, into ``work``:
    nu_c, eta_tilde, tau, sigma or S, lam (rows W_*)."""
    nu_c, nu_c_dot, eta_tilde = work[W_NU_C, :6], work[W_NU_C_DOT, :6], work[W_ETA_TILDE, :6]
    if cfg[C_LITERAL] > 0.0:
        _outer_literal(eta, eta_d, eta_d_dot, cfg, outer, nu_c, eta_tilde)
    else:
        _outer_velocity(eta, nu, eta_d, eta_d_dot, p_ddot, cfg, outer, nu_c, eta_tilde)
    _nu_c_rate(nu_c, cfg, outer, nu_c_dot)

    e = work[W_E, :6]
    for i in range(6):
        e[i] = nu[i] - nu_c[i]
    e[1] = 0.0  # sway and heave have no actuator
    e[2] = 0.0

    # base = M nu_c_dot + C_RB nu + C_A nu + D nu + g(eta) of the nominal model
    base, tmp = work[W_BASE, :6], work[W_TMP, :6]
    _matvec(m, nu_c_dot, base)
    kernels.coriolis_rigid_body_force(nu, p, tmp)
    base += tmp
    kernels.coriolis_added_force(nu, p, tmp)
    base += tmp
    kernels.damping_force(nu, p, tmp)
    base += tmp
    kernels.restoring(eta, r_g, p, tmp)
    base += tmp

    if method == M_AFT:
        _aftfontsmc(e, nu, base, m, m_inv, frozen, cfg, op_a, op_i, op_l, work)
    else:
        _baseline(method, e, base, m, frozen, cfg, ints, work)


# --- the REMUS-class autopilot ----------------------------------------------------------------


@_jit
def _remus_integrate(ints: FloatArray, k: int, rate: float, live: bool, cfg: FloatArray) -> float:
    """Integral k (REMUS_INTEGRALS) by forward Euler, clamped; it keeps its value unless live."""
    if live:
        lim = cfg[C_RM_ILIM + k]
        ints[0, k] = _clip(ints[0, k] + rate * cfg[C_DT], -lim, lim)
    return ints[0, k]


@_jit
def _remus(
    eta: FloatArray, nu: FloatArray, eta_d: FloatArray, eta_d_dot: FloatArray, cfg: FloatArray,
    p: FloatArray, m: FloatArray, frozen: FloatArray, ints: FloatArray, tmp: FloatArray,
    tau: FloatArray, nu_c: FloatArray, eta_tilde: FloatArray,
) -> None:  # fmt: skip
    """The REMUS-class autopilot (module docstring); its integrals in ints[0] (REMUS_INTEGRALS).

    ``frozen`` (6,) stops: thrust (row u) the along-track and surge integrals, the rudder
    (row r) the ILOS and heading ones, the shifter (row q) the depth and pitch ones.
    """
    vn, ve, vd = eta_d_dot[0], eta_d_dot[1], eta_d_dot[2]
    # The path-tangent course; the reference heading where the path has no horizontal speed.
    chi = eta_d[5] if vn * vn + ve * ve <= 1e-18 else math.atan2(ve, vn)
    c, s = math.cos(chi), math.sin(chi)
    dx, dy = eta[0] - eta_d[0], eta[1] - eta_d[1]
    x_e, y_e = dx * c + dy * s, -dx * s + dy * c
    live_u, live_r, live_q = frozen[0] == 0.0, frozen[5] == 0.0, frozen[4] == 0.0

    # Surge: the path speed, an along-track PI, and a PI on the speed with drag feed-forward.
    k_x, k_ix, cmax = cfg[C_RM_KX], cfg[C_RM_KIX], cfg[C_RM_XCMAX]
    i_x = _remus_integrate(ints, I_ALONG, x_e, live_u, cfg)
    corr = _clip(-(k_x * x_e + k_ix * i_x), -cmax, cmax)
    speed = math.sqrt(vn * vn + ve * ve + vd * vd)
    u_c = _clip(speed + corr, cfg[C_UMIN], cfg[C_UMAX])
    e_u = u_c - nu[0]
    i_u = _remus_integrate(ints, I_SURGE, e_u, live_u, cfg)
    kernels.damping_force(nu, p, tmp)
    tau_u = m[0, 0] * (cfg[C_RM_KU] * e_u + cfg[C_RM_KIU] * i_u) + tmp[0]

    # Heading: ILOS (its integral from the last period's value), then the yaw PID.
    delta, k_y = cfg[C_RM_DELTA], cfg[C_RM_KY]
    arg = y_e + k_y * ints[0, I_CROSS]
    psi_d = chi - math.atan(arg / delta)
    _remus_integrate(ints, I_CROSS, delta * y_e / (delta * delta + arg * arg), live_r, cfg)
    e_psi = _ssa(psi_d - eta[5])
    k_r = cfg[C_RM_KR]
    r_raw = cfg[C_RM_KPSI] / k_r * e_psi
    rmax = cfg[C_RATEMAX]
    r_c = _clip(r_raw, -rmax, rmax)
    i_psi = _remus_integrate(ints, I_HEADING, e_psi, live_r and r_c == r_raw, cfg)
    tau_r = m[5, 5] * (k_r * (r_c - nu[5]) + cfg[C_RM_KIPSI] * i_psi)

    # Depth -> pitch -> moving mass (z down, nose up positive: too deep pitches up).
    e_z = eta[2] - eta_d[2]
    previous = ints[0, I_DEPTH]
    i_z = _remus_integrate(ints, I_DEPTH, e_z, live_q, cfg)
    theta_path = -math.atan2(vd, math.sqrt(vn * vn + ve * ve))
    theta_raw = theta_path + math.atan(cfg[C_RM_KZ] * e_z + cfg[C_RM_KIZ] * i_z)
    theta_max = cfg[C_THETAMAX]
    theta_d = _clip(theta_raw, -theta_max, theta_max)
    if theta_d != theta_raw:  # the glide slope: the depth error is not integrated there
        ints[0, I_DEPTH] = previous
    e_th = theta_d - eta[4]
    k_q = cfg[C_RM_KQ]
    q_raw = cfg[C_RM_KTH] / k_q * e_th
    qmax = cfg[C_QMAX] if cfg[C_QMAX] > 0.0 else rmax
    q_c = _clip(q_raw, -qmax, qmax)
    i_th = _remus_integrate(ints, I_PITCH, e_th, live_q and q_c == q_raw, cfg)
    tau_q = m[4, 4] * (k_q * (q_c - nu[4]) + cfg[C_RM_KITH] * i_th)

    tau[0], tau[1], tau[2] = tau_u, 0.0, 0.0
    tau[3] = m[3, 3] * (-cfg[C_RM_KPHI] * eta[3] - cfg[C_RM_KP] * nu[3])
    tau[4], tau[5] = tau_q, tau_r
    nu_c[0], nu_c[1], nu_c[2], nu_c[3], nu_c[4], nu_c[5] = u_c, 0.0, 0.0, 0.0, q_c, r_c
    eta_tilde[0], eta_tilde[1], eta_tilde[2] = dx, dy, e_z
    eta_tilde[3], eta_tilde[4], eta_tilde[5] = eta[3], eta[4] - theta_d, -e_psi


# --- allocation -------------------------------------------------------------------------------


@_jit
def _allocate(
    tau: FloatArray, eta: FloatArray, nu: FloatArray, p: FloatArray, cfg: FloatArray,
    command: FloatArray, act: FloatArray, sat: FloatArray,
) -> None:  # fmt: skip
    """Invert the actuator maps for tau = [X, ., ., K, M, N] (module docstring): the normalized
    command (4,), the physical values (4,) and which channels saturated (4,)."""
    w = cfg[C_W]
    phi, theta = eta[3], eta[4]
    tilt = w * math.cos(theta) * math.cos(phi)
    dx_max, dy_max = cfg[C_XGMAX], cfg[C_YGMAX]
    dx_raw = -tau[4] / tilt
    dx = _clip(dx_raw, -dx_max, dx_max)
    u = nu[0]
    u_eff = max(u, cfg[C_FLOOR])
    n_per_rad = -p[kernels.P_D_LEVER] * p[kernels.P_Y_UUD] * u_eff * u_eff
    t_fwd, t_rev = p[kernels.P_T_FWD], p[kernels.P_T_REV]
    d_max = p[kernels.P_D_MAX]
    thrust = _clip(tau[0], -t_rev, t_fwd)
    dy_raw = delta_raw = thrust_raw = 0.0
    dy = delta = 0.0
    yaw_dx, yaw_dy = w * math.cos(theta) * math.sin(phi), w * math.sin(theta)
    # Roll needs the thrust (its reaction torque), thrust the rudder (its drag), the rudder the
    # roll masses (their yaw coupling): a fixed point whose couplings are small, so a few sweeps
    # converge to rounding (within 1e-12, or 20 sweeps).
    for _ in range(20):
        previous = thrust
        dy_raw = (tau[3] - p[kernels.P_K_PER_T] * thrust) / tilt
        dy = _clip(dy_raw, -dy_max, dy_max)
        n_masses = dx * yaw_dx + dy * yaw_dy
        delta_raw = (tau[5] - n_masses) / n_per_rad
        delta = _clip(delta_raw, -d_max, d_max)
        thrust_raw = tau[0] - p[kernels.P_X_UUDD] * u * abs(u) * delta * delta
        thrust = _clip(thrust_raw, -t_rev, t_fwd)
        if abs(thrust - previous) <= 1e-12 * (1.0 + abs(thrust)):
            break
    t_limit = t_fwd if thrust >= 0 else t_rev
    command[0] = thrust / t_limit if t_limit > 0 else 0.0
    command[1] = delta / d_max
    command[2] = dx / dx_max
    command[3] = dy / dy_max
    act[0], act[1], act[2], act[3] = thrust, delta, dx, dy
    sat[0] = 1.0 if thrust != thrust_raw else 0.0
    sat[1] = 1.0 if delta != delta_raw else 0.0
    sat[2] = 1.0 if dx != dx_raw else 0.0
    sat[3] = 1.0 if dy != dy_raw else 0.0


@_jit
def controller_step(
    method: int,
    eta: FloatArray,
    nu: FloatArray,
    eta_d: FloatArray,
    eta_d_dot: FloatArray,
    p_ddot: FloatArray,
    cfg: FloatArray,
    p: FloatArray,
    m: FloatArray,
    m_inv: FloatArray,
    r_g: FloatArray,
    outer: FloatArray,
    frozen: FloatArray,
    ints: FloatArray,
    op_a: tuple[Any, ...],
    op_i: tuple[Any, ...],
    op_l: tuple[Any, ...],
    work: FloatArray,
    out: FloatArray,
) -> None:
    """One control period into ``out`` (:data:`OUTPUT`), the state arrays updated in place."""
    nu_c, eta_tilde = work[W_NU_C, :6], work[W_ETA_TILDE, :6]
    tau, sliding, lam = work[W_TAU, :6], work[W_SLIDING, :6], work[W_LAM, :3]
    lam[:] = 0.0
    if method == M_REMUS:
        sliding[:] = 0.0
        _remus(eta, nu, eta_d, eta_d_dot, cfg, p, m, frozen, ints, work[W_TMP, :6], tau, nu_c,
               eta_tilde)  # fmt: skip
    else:
        _inner(method, eta, nu, eta_d, eta_d_dot, p_ddot, cfg, p, m, m_inv, r_g, outer,
               frozen, ints, op_a, op_i, op_l, work)  # fmt: skip

    command, act, sat = out[O_COMMAND], out[O_ACTUATORS], out[O_SATURATED]
    _allocate(tau, eta, nu, p, cfg, command, act, sat)
    # The anti-windup mask by DOF row: thrust -> u, rudder -> r, x_G -> q, y_G -> p.
    if cfg[C_ANTIWINDUP] > 0.0:
        frozen[:] = 0.0
        frozen[0], frozen[5], frozen[4], frozen[3] = sat[0], sat[1], sat[2], sat[3]
    # The servo model (authority.servo_constants): rudder (row r), shifter (row q), roll masses
    # (row p), set-points as the plant maps the command.
    for k in range(3):
        c = command[1 + k]
        target = math.asin(c * cfg[C_SV_SCALE + k]) if k == 2 else c * cfg[C_SV_SCALE + k]
        move = (target - outer[S_SERVO + k]) * cfg[C_SV_GAIN + k]
        reach = cfg[C_SV_REACH + k]
        outer[S_SERVO + k] += _clip(move, -reach, reach)
        if abs(move) > reach and cfg[C_ANTIWINDUP] > 0.0 and cfg[C_AW_RATE] > 0.0:
            frozen[5 - k] = 1.0
    out[O_TAU] = tau
    out[O_NU_C] = nu_c
    out[O_ETA_TILDE] = eta_tilde
    out[O_SLIDING] = sliding
    out[O_LAM] = lam


# --- the controller ---------------------------------------------------------------------------


def _buffers(op: FastFractional) -> tuple[NDArray[np.float64] | NDArray[np.int64], ...]:
    return (
        op._ring, op._hist, op._meta, op._x0, op._w_exact, op._decay, op._entry, op._c,
        np.array([op._scale]),
    )  # fmt: skip


@dataclass(frozen=True)
class ControllerState:
    """Everything one control period hands the next, in arrays the kernels update in place.

    The gains are not in it (they are the configuration array), so :meth:`Controller.set_gains`
    keeps this whole and a change of gains acts from the next step on the same state.
    """

    outer: FloatArray  # (OUTER.size,) the outer loop's integrals and nu_c filter, the servos
    frozen: FloatArray  # (6,) the anti-windup mask of the last period, by DOF row
    integrals: FloatArray  # (3, 6) the baselines' integrals; REMUS's in row 0 (REMUS_INTEGRALS)
    d_alpha: FastFractional  # D^a e, Caputo (6 channels)
    i_shaping: FastFractional  # D^(a-1) of sig^(m1/m2)(e) and sig^(p1/p2)(e) (12 channels)
    i_lam: FastFractional  # D^(a-1) of the adaptive law's input (3 channels)

    @classmethod
    def zero(cls, alpha: float, dt: float) -> ControllerState:
        """The state at rest for fractional order ``alpha`` and period ``dt``."""
        return cls(
            outer=np.zeros(OUTER.size), frozen=np.zeros(6), integrals=np.zeros((3, 6)),
            d_alpha=FastFractional(alpha, 6, dt, caputo=True),
            i_shaping=FastFractional(alpha - 1.0, 12, dt), i_lam=FastFractional(alpha - 1.0, 3, dt),
        )  # fmt: skip

    def reset(self) -> None:
        """Back to rest, in place (the kernels hold views of these arrays)."""
        self.outer[:] = 0.0
        self.frozen[:] = 0.0
        self.integrals[:] = 0.0
        for op in (self.d_alpha, self.i_shaping, self.i_lam):
            op.reset()


class Controller:
    """Dual-loop trajectory-tracking controller (paper Fig. 2) with a selectable inner law, or
    the REMUS-class autopilot (method "remus") in place of both loops."""

    def __init__(self, *, method: str, gains: Gains, model: VehicleParams, dt: float) -> None:
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
        self.method, self.gains, self.model, self.dt = method, gains, model, dt
        self._code = METHODS.index(method)
        self._cfg = pack_config(method, gains, model, dt)
        self._p = kernels.pack_params(model)
        self._m = np.array(model.mass_matrix)
        self._m_inv = np.array(model.mass_matrix_inv)
        self._r_g = np.array(model.rigid_body.r_g_m)
        self._work = np.zeros((N_WORK, 12))  # scratch rows for controller_step
        self.state = ControllerState.zero(gains.fontsm.alpha, dt)
        s = self.state
        self._bufs = (_buffers(s.d_alpha), _buffers(s.i_shaping), _buffers(s.i_lam))

    def set_gains(self, gains: Gains) -> None:
        """New gains from the next step on, keeping :attr:`state` (integrals, filters, the
        fractional memory and the adaptive estimates).

        The configuration array is repacked and swapped whole, so a step sees the old gains or
        the new ones, never a mix. ValueError when :func:`needs_rebuild` (fontsm.alpha or
        guidance.mode changed): that needs a new controller, which the caller refuses while
        armed.
        """
        if needs_rebuild(self.gains, gains):
            raise ValueError("fontsm.alpha or guidance.mode changed: build a new controller")
        self._cfg = pack_config(self.method, gains, self.model, self.dt)
        if not gains.guidance.anti_windup:
            self.state.frozen[:] = 0.0  # else the last saturation mask would stay frozen for good
        self.gains = gains

    def reset(self) -> None:
        self.state.reset()

    def step_into(
        self, ref: ReferenceSample, eta: FloatArray, nu: FloatArray, row: FloatArray
    ) -> None:
        """One period, written into a flat output row (N_OUT,) laid out as :data:`OUTPUT`."""
        # mypy's view of a numba Dispatcher counts no star-argument
        controller_step(  # type: ignore[call-arg]
            self._code, eta, nu, ref.eta_d, ref.eta_d_dot, ref.p_ddot, *self.kernel_state(), row
        )

    def kernel_state(self) -> tuple[Any, ...]:
        """The arguments of :func:`controller_step` after the reference and before the output
        row (configuration, model, state, scratch): what a compiled caller (the study loop)
        passes to step the same controller as :meth:`step_into` does."""
        s = self.state
        return (self._cfg, self._p, self._m, self._m_inv, self._r_g, s.outer, s.frozen,
                s.integrals, *self._bufs, self._work)  # fmt: skip

    @property
    def code(self) -> int:
        """The method's number, :func:`controller_step`'s first argument."""
        return self._code

    def step(self, ref: ReferenceSample, eta: FloatArray, nu: FloatArray) -> ControlOutput:
        row = np.empty(N_OUT)
        self.step_into(
            ref, np.asarray(eta, dtype=np.float64), np.asarray(nu, dtype=np.float64), row
        )
        return output_from_row(row)


def make_controller(*, method: str, gains: Gains, model: VehicleParams, dt: float) -> Controller:
    """The controller for ``method`` with ``gains`` on the nominal ``model`` at period ``dt``."""
    return Controller(method=method, gains=gains, model=model, dt=dt)
