"""The controller compiled: one numba call per control period.

:class:`FastController` computes exactly what :class:`controller_service.controller.Controller`
computes (the readable reference, which the tests hold it to), for the default ``velocity``
guidance; the ``literal`` guidance of the paper notes runs on the reference only. Python's
per-call overhead on dozens of 6-vectors is what limits the reference (about 500 us a step);
compiled, a step costs a few microseconds.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from auv_core import kernels
from auv_core.fractional import FastFractional, soe_step
from auv_core.kinematics import FloatArray, rotation_nb_into
from auv_core.params import VehicleParams
from auv_core.trajectories import ReferenceSample, tangent_angles
from controller_service.allocation import servo_constants
from controller_service.config import METHODS, Gains
from controller_service.controller import N_OUT, Controller, ControlOutput, output_from_row
from controller_service.guidance import authority
from controller_service.parameters import needs_rebuild
from controller_service.remus import integral_bound

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")

# Slots of the configuration array (6-vectors take 6 slots).
C_KETA, C_KS, C_RHO, C_OM, C_ILIM = 0, 6, 12, 18, 24
C_X1, C_X2, C_X3, C_X4 = 30, 36, 42, 48
C_L_A, C_L_B, C_L_C = 54, 60, 66  # baseline gain vectors (method-specific meaning)
C_PHI, C_LAM0 = 72, 75
C_KM, C_KP, C_KZ, C_KH = 78, 79, 80, 81
C_DELTA, C_DEADZONE = 82, 83
C_MAXCORR, C_UMIN, C_UMAX, C_RATEMAX, C_THETAMAX, C_FILTER = 84, 85, 86, 87, 88, 89
C_ANTIWINDUP, C_FLOOR, C_DT = 90, 91, 92
C_B_K1, C_B_K2, C_B_EPS, C_B_LS, C_B_SCALE = 93, 94, 95, 96, 97  # baseline scalars
C_W, C_XGMAX, C_YGMAX = 98, 99, 100
C_B_PHI = 101  # baseline boundary layer (0: sign(S))
# The actuators' authority (guidance.Authority) and the servo model (allocation.ServoModel).
C_QMAX, C_ALPHA_TH, C_ALPHA_PSI_U2, C_AW_RATE, C_GLIDE = 102, 103, 104, 105, 106
C_SV_SCALE, C_SV_GAIN, C_SV_REACH = 107, 110, 113  # 3 slots each: rudder, shifter, roll
C_JERK_TH, C_JERK_PSI_U2 = 116, 117
# The REMUS-class autopilot (controller_service.remus): its gains, and the clamps of its six
# integrals (remus.INTEGRALS order) as bounds on the integral itself.
C_RM_KX, C_RM_KIX, C_RM_XCMAX, C_RM_KU, C_RM_KIU = 118, 119, 120, 121, 122
C_RM_DELTA, C_RM_KY, C_RM_KPSI, C_RM_KR, C_RM_KIPSI = 123, 124, 125, 126, 127
C_RM_KZ, C_RM_KIZ, C_RM_KTH, C_RM_KQ, C_RM_KITH = 128, 129, 130, 131, 132
C_RM_KPHI, C_RM_KP, C_RM_ILIM = 133, 134, 135  # C_RM_ILIM: 6 slots
N_CFG = 141

M_AFT, M_1, M_2, M_3, M_REMUS = 0, 1, 2, 3, 4

# Outer-loop state: integral (6), previous nu_c (6), filtered nu_c_dot (6), started (1), the
# rate-limited theta_c (1), and the servo model's positions (3: rudder, shifter, roll masses).
S_INT, S_PREV, S_NUCD, S_STARTED, S_THC, S_SERVO = 0, 6, 12, 18, 19, 20
N_OUTER = 23


def pack_config(method: str, gains: Gains, model: VehicleParams, dt: float) -> FloatArray:
    """Flatten the gains for ``method`` into the kernel's configuration array."""
    if gains.guidance.mode != "velocity":
        raise ValueError("the compiled controller implements the 'velocity' guidance only")
    cfg = np.zeros(N_CFG)
    kin, gd = gains.kinematic, gains.guidance
    scale = np.array([gd.position_gain_scale] * 3 + [1.0] * 3)
    cfg[C_KETA : C_KETA + 6] = np.array(kin.kappa_eta) * scale
    cfg[C_KS : C_KS + 6] = np.array(kin.kappa_s) * scale
    cfg[C_RHO : C_RHO + 6] = np.array(kin.rho_s) * scale
    cfg[C_OM : C_OM + 6] = kin.omega_s
    cfg[C_ILIM : C_ILIM + 6] = gd.integral_limit
    f, r, a = gains.fontsm, gains.reaching, gains.adaptive
    cfg[C_X1 : C_X1 + 6], cfg[C_X2 : C_X2 + 6] = f.X1, f.X2
    cfg[C_X3 : C_X3 + 6], cfg[C_X4 : C_X4 + 6] = r.X3, r.X4
    cfg[C_PHI : C_PHI + 3], cfg[C_LAM0 : C_LAM0 + 3] = a.phi, a.lam0
    cfg[C_KM], cfg[C_KP] = f.m1 / f.m2, f.p1 / f.p2
    cfg[C_KZ], cfg[C_KH] = r.z1 / r.z2, r.h1 / r.h2
    cfg[C_DELTA], cfg[C_DEADZONE] = r.delta_s, a.dead_zone
    cfg[C_MAXCORR], cfg[C_UMIN], cfg[C_UMAX] = gd.max_correction_m_s, gd.u_min_m_s, gd.u_max_m_s
    auth = authority(model, gd, gains.allocation.speed_floor_m_s)
    cfg[C_RATEMAX], cfg[C_THETAMAX] = gd.rate_max_rad_s, auth.theta_max_rad
    cfg[C_QMAX], cfg[C_ALPHA_TH] = auth.pitch_rate_rad_s, auth.pitch_accel_rad_s2
    cfg[C_ALPHA_PSI_U2], cfg[C_AW_RATE] = auth.yaw_accel_per_u2, float(gd.anti_windup_rate)
    cfg[C_GLIDE] = float(auth.glide_slope)
    cfg[C_JERK_TH], cfg[C_JERK_PSI_U2] = auth.pitch_jerk_rad_s3, auth.yaw_jerk_per_u2
    servo = servo_constants(model, dt)
    cfg[C_SV_SCALE : C_SV_SCALE + 3] = servo[0]
    cfg[C_SV_GAIN : C_SV_GAIN + 3] = servo[1]
    cfg[C_SV_REACH : C_SV_REACH + 3] = servo[2]
    cfg[C_FILTER], cfg[C_ANTIWINDUP] = gd.nu_c_dot_filter_s, float(gd.anti_windup)
    cfg[C_FLOOR], cfg[C_DT] = gains.allocation.speed_floor_m_s, dt
    if method == "method1":
        m1 = gains.method1
        cfg[C_L_A : C_L_A + 6], cfg[C_L_B : C_L_B + 6], cfg[C_L_C : C_L_C + 6] = m1.l4, m1.l5, m1.l6
        cfg[C_B_K1], cfg[C_B_K2] = 2.0 * m1.z1 - 1.0, 2.0 * m1.z2 - 1.0
        cfg[C_B_EPS], cfg[C_B_LS], cfg[C_B_SCALE] = m1.eps_s, m1.l_s, float(m1.scale_by_mass)
        cfg[C_B_PHI] = m1.boundary_layer
    elif method == "method2":
        m2 = gains.method2
        cfg[C_L_A : C_L_A + 6], cfg[C_L_B : C_L_B + 6] = m2.l2, m2.l3
        cfg[C_B_K1], cfg[C_B_K2] = m2.gamma1, m2.q1
        cfg[C_B_EPS], cfg[C_B_LS], cfg[C_B_SCALE] = m2.eps_s, m2.l_s, float(m2.scale_by_mass)
        cfg[C_B_PHI] = m2.boundary_layer
    elif method == "method3":
        m3 = gains.method3
        cfg[C_L_A : C_L_A + 6] = m3.l1
        cfg[C_B_EPS], cfg[C_B_LS], cfg[C_B_SCALE] = m3.eps_s, m3.l_s, float(m3.scale_by_mass)
        cfg[C_B_PHI] = m3.boundary_layer
    elif method == "remus":
        rm = gains.remus
        cfg[C_RM_KX], cfg[C_RM_KIX], cfg[C_RM_XCMAX] = rm.k_x, rm.k_ix, rm.along_max_m_s
        cfg[C_RM_KU], cfg[C_RM_KIU] = rm.k_u, rm.k_iu
        cfg[C_RM_DELTA], cfg[C_RM_KY] = rm.lookahead_m, rm.k_y
        cfg[C_RM_KPSI], cfg[C_RM_KR], cfg[C_RM_KIPSI] = rm.k_psi, rm.k_r, rm.k_ipsi
        cfg[C_RM_KZ], cfg[C_RM_KIZ] = rm.k_z, rm.k_iz
        cfg[C_RM_KTH], cfg[C_RM_KQ], cfg[C_RM_KITH] = rm.k_theta, rm.k_q, rm.k_itheta
        cfg[C_RM_KPHI], cfg[C_RM_KP] = rm.k_phi, rm.k_p
        cfg[C_RM_ILIM : C_RM_ILIM + 6] = [
            integral_bound(rm.along_int_max_m_s, rm.k_ix),
            integral_bound(rm.surge_int_max_m_s2, rm.k_iu),
            integral_bound(rm.cross_int_max_m, rm.k_y),
            integral_bound(rm.heading_int_max_rad_s2, rm.k_ipsi),
            integral_bound(rm.depth_int_max, rm.k_iz),
            integral_bound(rm.pitch_int_max_rad_s2, rm.k_itheta),
        ]
    cfg[C_W], cfg[C_XGMAX], cfg[C_YGMAX] = (
        model.rigid_body.weight_N,
        model.x_g_max_m,
        model.y_g_max_m,
    )
    cfg.setflags(write=False)
    return cfg


@_jit
def _sig(x: float, k: float) -> float:
    if x > 0.0:
        return x**k
    if x < 0.0:
        return -((-x) ** k)
    return 0.0


@_jit
def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@_jit
def _switch_unit(s: float, phi: float) -> float:
    """sign(s) for phi = 0, else sat(s / phi) = clip(s / phi, -1, 1) (laws.switching)."""
    return _sign(s) if phi == 0.0 else _clip(s / phi, -1.0, 1.0)


@_jit
def _ssa(x: float) -> float:
    two_pi = 2.0 * math.pi
    y = (x + math.pi) - two_pi * math.floor((x + math.pi) / two_pi) - math.pi
    return -math.pi if y >= math.pi else y


@_jit
def _clip(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


@_jit
def _outer(
    eta: FloatArray,
    nu: FloatArray,
    eta_d: FloatArray,
    eta_d_dot: FloatArray,
    p_ddot: FloatArray,
    cfg: FloatArray,
    st: FloatArray,
    nu_c: FloatArray,
    nu_c_dot: FloatArray,
    eta_tilde: FloatArray,
) -> None:
    """Outer loop, 'velocity' guidance (controller_service.guidance.OuterLoop._velocity)."""
    dt = cfg[C_DT]
    sphi, cphi = math.sin(eta[3]), math.cos(eta[3])
    sth, cth = math.sin(eta[4]), math.cos(eta[4])
    r = np.empty((3, 3))
    rotation_nb_into(eta[3], eta[4], eta[5], r)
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
    if abs(theta_c) > cfg[C_THETAMAX]:  # the glide slope (guidance.OuterLoop._velocity)
        theta_c = math.copysign(cfg[C_THETAMAX], theta_c)
        theta_c_dot = 0.0
        if cfg[C_GLIDE] > 0.0:
            st[S_INT + 2] = depth_integral
    q_max = cfg[C_QMAX]
    if q_max > 0.0:  # the rate-limited theta_c (guidance.OuterLoop._rate_limited_pitch)
        theta_c_dot = _clip(theta_c_dot, -q_max, q_max)
        previous = st[S_THC]
        if st[S_STARTED] > 0.0 and abs(theta_c - previous) > q_max * dt:
            step = math.copysign(q_max * dt, theta_c - previous)
            theta_c, theta_c_dot = previous + step, math.copysign(q_max, step)
    st[S_THC] = theta_c
    u_c = _clip(math.sqrt(vn * vn + ve * ve + vd * vd), cfg[C_UMIN], cfg[C_UMAX])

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
        if alpha > 0.0:  # guidance.rate_bound
            q0 = alpha / (k_eta + k_s + rho / om)
            c = alpha * alpha / (2.0 * jerks[j])
            q_stop = math.sqrt(c * c + 2.0 * alpha * abs(eta_tilde[i])) - c
            bound = math.sqrt(q0 * q0 + q_stop * q_stop)
            if abs(feedback) > bound:
                feedback = math.copysign(bound, feedback)
                st[S_INT + i] = previous
        rate[j] = ref_rate[j] + feedback
    rmax = cfg[C_RATEMAX]
    qmax = q_max if q_max > 0.0 else rmax
    nu_c[0], nu_c[1], nu_c[2] = u_c, nu[1], nu[2]
    nu_c[3] = _clip(rate[0] - sth * rate[2], -rmax, rmax)
    nu_c[4] = _clip(cphi * rate[1] + cth * sphi * rate[2], -qmax, qmax)
    nu_c[5] = _clip(-sphi * rate[1] + cth * cphi * rate[2], -rmax, rmax)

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


@_jit
def _matvec(m: FloatArray, x: FloatArray, out: FloatArray) -> None:
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc += m[i, j] * x[j]
        out[i] = acc


@_jit
def _allocate(
    tau: FloatArray, eta: FloatArray, nu: FloatArray, p: FloatArray, cfg: FloatArray,
    command: FloatArray, act: FloatArray, sat: FloatArray,
) -> None:  # fmt: skip
    """controller_service.allocation.allocate, compiled."""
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
def _remus_integrate(ints: FloatArray, k: int, rate: float, live: bool, cfg: FloatArray) -> float:
    """Integral k of the REMUS autopilot (remus.RemusAutopilot._integrate)."""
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
    """controller_service.remus.RemusAutopilot.step, compiled; integrals in ints[0, :6]."""
    vn, ve, vd = eta_d_dot[0], eta_d_dot[1], eta_d_dot[2]
    chi = eta_d[5] if vn * vn + ve * ve <= 1e-18 else math.atan2(ve, vn)
    c, s = math.cos(chi), math.sin(chi)
    dx, dy = eta[0] - eta_d[0], eta[1] - eta_d[1]
    x_e, y_e = dx * c + dy * s, -dx * s + dy * c
    live_u, live_r, live_q = frozen[0] == 0.0, frozen[5] == 0.0, frozen[4] == 0.0

    k_x, k_ix, cmax = cfg[C_RM_KX], cfg[C_RM_KIX], cfg[C_RM_XCMAX]
    i_x = _remus_integrate(ints, 0, x_e, live_u, cfg)
    corr = _clip(-(k_x * x_e + k_ix * i_x), -cmax, cmax)
    speed = math.sqrt(vn * vn + ve * ve + vd * vd)
    u_c = _clip(speed + corr, cfg[C_UMIN], cfg[C_UMAX])
    e_u = u_c - nu[0]
    i_u = _remus_integrate(ints, 1, e_u, live_u, cfg)
    kernels.damping_force(nu, p, tmp)
    tau_u = m[0, 0] * (cfg[C_RM_KU] * e_u + cfg[C_RM_KIU] * i_u) + tmp[0]

    delta, k_y = cfg[C_RM_DELTA], cfg[C_RM_KY]
    arg = y_e + k_y * ints[0, 2]
    psi_d = chi - math.atan(arg / delta)
    _remus_integrate(ints, 2, delta * y_e / (delta * delta + arg * arg), live_r, cfg)
    e_psi = _ssa(psi_d - eta[5])
    k_r = cfg[C_RM_KR]
    r_raw = cfg[C_RM_KPSI] / k_r * e_psi
    rmax = cfg[C_RATEMAX]
    r_c = _clip(r_raw, -rmax, rmax)
    i_psi = _remus_integrate(ints, 3, e_psi, live_r and r_c == r_raw, cfg)
    tau_r = m[5, 5] * (k_r * (r_c - nu[5]) + cfg[C_RM_KIPSI] * i_psi)

    e_z = eta[2] - eta_d[2]
    previous = ints[0, 4]
    i_z = _remus_integrate(ints, 4, e_z, live_q, cfg)
    theta_path = -math.atan2(vd, math.sqrt(vn * vn + ve * ve))
    theta_raw = theta_path + math.atan(cfg[C_RM_KZ] * e_z + cfg[C_RM_KIZ] * i_z)
    theta_max = cfg[C_THETAMAX]
    theta_d = _clip(theta_raw, -theta_max, theta_max)
    if theta_d != theta_raw:
        ints[0, 4] = previous
    e_th = theta_d - eta[4]
    k_q = cfg[C_RM_KQ]
    q_raw = cfg[C_RM_KTH] / k_q * e_th
    qmax = cfg[C_QMAX] if cfg[C_QMAX] > 0.0 else rmax
    q_c = _clip(q_raw, -qmax, qmax)
    i_th = _remus_integrate(ints, 5, e_th, live_q and q_c == q_raw, cfg)
    tau_q = m[4, 4] * (k_q * (q_c - nu[4]) + cfg[C_RM_KITH] * i_th)

    tau[0], tau[1], tau[2] = tau_u, 0.0, 0.0
    tau[3] = m[3, 3] * (-cfg[C_RM_KPHI] * eta[3] - cfg[C_RM_KP] * nu[3])
    tau[4], tau[5] = tau_q, tau_r
    nu_c[0], nu_c[1], nu_c[2], nu_c[3], nu_c[4], nu_c[5] = u_c, 0.0, 0.0, 0.0, q_c, r_c
    eta_tilde[0], eta_tilde[1], eta_tilde[2] = dx, dy, e_z
    eta_tilde[3], eta_tilde[4], eta_tilde[5] = eta[3], eta[4] - theta_d, -e_psi


@_jit
def _inner(
    method: int, eta: FloatArray, nu: FloatArray, eta_d: FloatArray, eta_d_dot: FloatArray,
    p_ddot: FloatArray, cfg: FloatArray, p: FloatArray, m: FloatArray, m_inv: FloatArray,
    r_g: FloatArray, outer: FloatArray, frozen: FloatArray, ints: FloatArray,
    op_a: tuple[Any, ...], op_i: tuple[Any, ...], op_l: tuple[Any, ...], work: FloatArray,
) -> None:  # fmt: skip
    """The outer loop and the inner law of the four methods of the paper: tau into work[6],
    sigma or S into work[7], lam into work[9, :3], nu_c and eta_tilde into work[0], work[2]."""
    nu_c, nu_c_dot, eta_tilde = work[0, :6], work[1, :6], work[2, :6]
    _outer(eta, nu, eta_d, eta_d_dot, p_ddot, cfg, outer, nu_c, nu_c_dot, eta_tilde)
    tau, sliding, shaping = work[6, :6], work[7, :6], work[8, :6]
    lam = work[9, :3]

    e = work[3, :6]
    for i in range(6):
        e[i] = nu[i] - nu_c[i]
    e[1] = 0.0
    e[2] = 0.0

    # base = M nu_c_dot + C_RB nu + C_A nu + D nu + g(eta)
    base, tmp = work[4, :6], work[5, :6]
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
        d_e = work[10, :6]
        soe_step(e, op_a[0], op_a[1], op_a[2], op_a[3], True, op_a[4], op_a[5], op_a[6],
                 op_a[7], op_a[8][0], d_e)  # fmt: skip
        x_i = work[11]
        for i in range(6):
            live = 1.0 - frozen[i]
            x_i[i] = _sig(e[i], cfg[C_KM]) * live
            x_i[6 + i] = _sig(e[i], cfg[C_KP]) * live
        i_out = work[12]
        soe_step(x_i, op_i[0], op_i[1], op_i[2], op_i[3], False, op_i[4], op_i[5], op_i[6],
                 op_i[7], op_i[8][0], i_out)  # fmt: skip
        sig_norm2 = 0.0
        for i in range(6):
            sliding[i] = d_e[i] + cfg[C_X1 + i] * i_out[i] + cfg[C_X2 + i] * i_out[6 + i]
            sig_norm2 += sliding[i] * sliding[i]
        a = work[13, :6]
        _matvec(m_inv, sliding, a)
        a_norm = 0.0
        speed = 0.0
        for i in range(6):
            a_norm += a[i] * a[i]
            speed += nu[i] * nu[i]
        a_norm = math.sqrt(a_norm)
        speed = math.sqrt(speed)
        active = 1.0 if math.sqrt(sig_norm2) > cfg[C_DEADZONE] else 0.0
        powers = work[14, :3]
        powers[0], powers[1], powers[2] = 1.0, speed, speed * speed
        x_l = work[15, :3]
        for k in range(3):
            x_l[k] = cfg[C_PHI + k] * a_norm * powers[k] * active
        l_out = work[16, :3]
        soe_step(x_l, op_l[0], op_l[1], op_l[2], op_l[3], False, op_l[4], op_l[5], op_l[6],
                 op_l[7], op_l[8][0], l_out)  # fmt: skip
        lam_sum = 0.0
        for k in range(3):
            lam[k] = cfg[C_LAM0 + k] + l_out[k]
            lam_sum += lam[k] * powers[k]
        for i in range(6):
            shaping[i] = cfg[C_X1 + i] * _sig(e[i], cfg[C_KM]) + cfg[C_X2 + i] * _sig(
                e[i], cfg[C_KP]
            )
        _matvec(m, shaping, tmp)
        reach_in = work[17, :6]
        for i in range(6):
            reach_in[i] = cfg[C_X3 + i] * _sig(sliding[i], cfg[C_KZ]) + cfg[C_X4 + i] * _sig(
                sliding[i], cfg[C_KH]
            )
        reach = work[18, :6]
        _matvec(m, reach_in, reach)
        for i in range(6):
            tau[i] = base[i] - tmp[i] - (a[i] / (a_norm + cfg[C_DELTA])) * lam_sum - reach[i]
    else:
        dt = cfg[C_DT]
        extra = work[10, :6]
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
                extra[i] = (
                    shaping[i] + cfg[C_B_EPS] * _switch_unit(s, cfg[C_B_PHI]) + cfg[C_B_LS] * s
                )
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
    """One control period into ``out`` (N_OUT = 39,), laid out as controller.OUT_SLICES:
    command 4, tau 6, nu_c 6, eta_tilde 6, sliding 6, lam 3, actuators 4, saturated 4."""
    nu_c, eta_tilde = work[0, :6], work[2, :6]
    tau, sliding, lam = work[6, :6], work[7, :6], work[9, :3]
    lam[:] = 0.0
    if method == M_REMUS:
        sliding[:] = 0.0
        _remus(eta, nu, eta_d, eta_d_dot, cfg, p, m, frozen, ints, work[5, :6], tau, nu_c,
               eta_tilde)  # fmt: skip
    else:
        _inner(method, eta, nu, eta_d, eta_d_dot, p_ddot, cfg, p, m, m_inv, r_g, outer,
               frozen, ints, op_a, op_i, op_l, work)  # fmt: skip

    command, act, sat = out[0:4], out[31:35], out[35:39]
    _allocate(tau, eta, nu, p, cfg, command, act, sat)
    if cfg[C_ANTIWINDUP] > 0.0:
        frozen[:] = 0.0
        frozen[0], frozen[5], frozen[4], frozen[3] = sat[0], sat[1], sat[2], sat[3]
    # allocation.ServoModel: rudder (row r), shifter (row q), roll masses (row p).
    for k in range(3):
        c = command[1 + k]
        target = math.asin(c * cfg[C_SV_SCALE + k]) if k == 2 else c * cfg[C_SV_SCALE + k]
        move = (target - outer[S_SERVO + k]) * cfg[C_SV_GAIN + k]
        reach = cfg[C_SV_REACH + k]
        outer[S_SERVO + k] += _clip(move, -reach, reach)
        if abs(move) > reach and cfg[C_ANTIWINDUP] > 0.0 and cfg[C_AW_RATE] > 0.0:
            frozen[5 - k] = 1.0
    out[4:10] = tau
    out[10:16] = nu_c
    out[16:22] = eta_tilde
    out[22:28] = sliding
    out[28:31] = lam


def _buffers(op: FastFractional) -> tuple[NDArray[np.float64] | NDArray[np.int64], ...]:
    return (
        op._ring, op._hist, op._meta, op._x0, op._w_exact, op._decay, op._entry, op._c,
        np.array([op._scale]),
    )  # fmt: skip


class FastController:
    """Compiled twin of :class:`controller_service.controller.Controller` ('velocity' guidance)."""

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
        alpha = gains.fontsm.alpha
        self._op_a = FastFractional(alpha, 6, dt, caputo=True)
        self._op_i = FastFractional(alpha - 1.0, 12, dt)
        self._op_l = FastFractional(alpha - 1.0, 3, dt)
        self._work = np.zeros((20, 12))  # scratch rows for controller_step
        # The operators reset in place, so these tuples of their arrays stay valid.
        self._bufs = (_buffers(self._op_a), _buffers(self._op_i), _buffers(self._op_l))
        self.reset()

    def set_gains(self, gains: Gains) -> None:
        """New gains from the next step on, keeping the state: integrals, filters, the
        fractional memory and the adaptive estimates.

        The configuration array is repacked and swapped whole, so a step sees the old gains or
        the new ones, never a mix. ValueError when :func:`needs_rebuild` (fontsm.alpha or
        guidance.mode changed): that needs a new controller, which the caller refuses while
        armed.
        """
        if needs_rebuild(self.gains, gains):
            raise ValueError("fontsm.alpha or guidance.mode changed: build a new controller")
        self._cfg = pack_config(self.method, gains, self.model, self.dt)
        if not gains.guidance.anti_windup:
            self._frozen[:] = 0.0  # else the last saturation mask would stay frozen for good
        self.gains = gains

    def reset(self) -> None:
        self._outer = np.zeros(N_OUTER)
        self._frozen = np.zeros(6)
        self._ints = np.zeros((3, 6))
        for op in (self._op_a, self._op_i, self._op_l):
            op.reset()

    def step_into(
        self, ref: ReferenceSample, eta: FloatArray, nu: FloatArray, row: FloatArray
    ) -> None:
        """One period, written into a flat output row (N_OUT,) laid out as OUT_SLICES."""
        controller_step(
            self._code,
            eta,
            nu,
            ref.eta_d,
            ref.eta_d_dot,
            ref.p_ddot,
            self._cfg,
            self._p,
            self._m,
            self._m_inv,
            self._r_g,
            self._outer,
            self._frozen,
            self._ints,
            *self._bufs,
            self._work,
            row,
        )

    def step(self, ref: ReferenceSample, eta: FloatArray, nu: FloatArray) -> ControlOutput:
        row = np.empty(N_OUT)
        self.step_into(
            ref, np.asarray(eta, dtype=np.float64), np.asarray(nu, dtype=np.float64), row
        )
        return output_from_row(row)


def make_controller(
    *, method: str, gains: Gains, model: VehicleParams, dt: float
) -> FastController | Controller:
    """The compiled controller where it applies ('velocity' guidance), else the reference."""
    if gains.guidance.mode == "velocity":
        return FastController(method=method, gains=gains, model=model, dt=dt)
    return Controller(method=method, gains=gains, model=model, dt=dt)
