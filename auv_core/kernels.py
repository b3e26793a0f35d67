"""Compiled scalar kernels of the AUV model, for the simulator's and the controller's hot loops.

The same physics as :mod:`auv_core.hydrodynamics`, written out scalar by scalar and compiled
with numba (cached on disk, so only the first run on a machine pays the compile). The tests
check every kernel against the matrix reference. Parameters travel as one flat float64 array
built by :func:`pack_params`, laid out by :data:`PARAMS`; the ``P_*`` constants, its slots taken
from that table, are what the kernels read (numba freezes module-level ints as constants).

numba's disk cache is keyed by each function's own file: a kernel in another module that
reads these constants or calls these kernels is not recompiled when this file changes, so
clear the ``__pycache__`` ``*.nbi``/``*.nbc`` files after changing a layout here.

Plant state vector ``x`` (:data:`STATE`, 16): eta (6), nu (6), thrust_N, rudder_rad, shifter_m,
roll_mass_rad. Actuator targets (4,): thrust_N, rudder_rad, shifter_m, roll_mass_rad, already
within limits.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from auv_core.hydrodynamics import added_mass_matrix, body_lift_rate_terms
from auv_core.kinematics import FloatArray, rotation_nb_into
from auv_core.layout import Layout
from auv_core.vehicle import VehicleParams

#: The packed parameter array: (name, width) in storage order; ``P_*`` are the slots kernels read.
PARAMS = Layout(
    (
        ("m_inv", 36), ("m_a", 36),  # M^-1 and M_A, row-major
        ("mass", 1), ("ixx", 1), ("iyy", 1), ("izz", 1),
        ("r_g", 3), ("r_b", 3),  # nominal CG, CB
        ("weight", 1), ("buoyancy", 1),
        ("x_u", 1), ("y_v", 1), ("z_w", 1), ("k_p", 1), ("m_q", 1), ("n_r", 1),
        ("x_uu", 1), ("y_vv", 1), ("z_ww", 1), ("k_pp", 1), ("m_qq", 1), ("n_rr", 1),
        ("n_vv", 1), ("m_ww", 1), ("y_rr", 1), ("z_qq", 1),
        ("y_uv", 1), ("y_ur", 1), ("n_uv", 1), ("n_ur", 1),  # horizontal lift (body)
        ("z_uw", 1), ("z_uq", 1), ("m_uw", 1), ("m_uq", 1),  # vertical lift (body + wing)
        ("thrust_fwd", 1), ("thrust_rev", 1), ("k_per_t", 1), ("thrust_tau", 1),
        ("rudder_max", 1), ("y_uud", 1), ("rudder_lever", 1), ("x_uudd", 1),
        ("rudder_rate", 1), ("rudder_bw", 1),
        ("shifter_mass", 1), ("shifter_stroke", 1), ("shifter_rate", 1), ("shifter_bw", 1),
        ("roll_moment", 1), ("roll_max", 1), ("roll_rate", 1), ("roll_bw", 1),
    )
)  # fmt: skip
P_MINV, P_MA, P_MASS, P_IXX, P_IYY, P_IZZ, P_RG, P_RB, P_W, P_B = PARAMS.starts(
    "m_inv", "m_a", "mass", "ixx", "iyy", "izz", "r_g", "r_b", "weight", "buoyancy"
)
P_XU, P_YV, P_ZW, P_KP, P_MQ, P_NR = PARAMS.starts("x_u", "y_v", "z_w", "k_p", "m_q", "n_r")
P_XUU, P_YVV, P_ZWW, P_KPP, P_MQQ, P_NRR = PARAMS.starts(
    "x_uu", "y_vv", "z_ww", "k_pp", "m_qq", "n_rr"
)
P_NVV, P_MWW, P_YRR, P_ZQQ = PARAMS.starts("n_vv", "m_ww", "y_rr", "z_qq")
P_YUV, P_YUR, P_NUV, P_NUR = PARAMS.starts("y_uv", "y_ur", "n_uv", "n_ur")
P_ZUW, P_ZUQ, P_MUW, P_MUQ = PARAMS.starts("z_uw", "z_uq", "m_uw", "m_uq")
P_T_FWD, P_T_REV, P_K_PER_T, P_T_TAU = PARAMS.starts(
    "thrust_fwd", "thrust_rev", "k_per_t", "thrust_tau"
)
P_D_MAX, P_Y_UUD, P_D_LEVER, P_X_UUDD, P_D_RATE, P_D_BW = PARAMS.starts(
    "rudder_max", "y_uud", "rudder_lever", "x_uudd", "rudder_rate", "rudder_bw"
)
P_S_MASS, P_S_STROKE, P_S_RATE, P_S_BW = PARAMS.starts(
    "shifter_mass", "shifter_stroke", "shifter_rate", "shifter_bw"
)
P_R_MOMENT, P_R_MAX, P_R_RATE, P_R_BW = PARAMS.starts(
    "roll_moment", "roll_max", "roll_rate", "roll_bw"
)
N_PARAMS = PARAMS.size

#: The plant state vector x (module docstring).
STATE = Layout(
    (("eta", 6), ("nu", 6), ("thrust", 1), ("rudder", 1), ("shifter", 1), ("roll_mass", 1))
)
N_STATE = STATE.size
X_ETA, X_NU = STATE.starts("eta", "nu")
X_THRUST, X_RUDDER, X_SHIFTER, X_ROLLMASS = STATE.starts("thrust", "rudder", "shifter", "roll_mass")
ETA, NU = STATE["eta"], STATE["nu"]  # slices, for kernels and readers of x
ACTUATORS = slice(X_THRUST, X_ROLLMASS + 1)  # the four actuator positions, in command order

# Disturbance coefficient columns, one row per DOF: D_i(t) = gain * (a_sin sin(w_sin t +
# ph_sin) + a_cos cos(w_cos t + ph_cos) + offset + rand_amp * U_i(k)), U uniform on [-1, 1).
D_GAIN, D_ASIN, D_WSIN, D_PHSIN, D_ACOS, D_WCOS, D_PHCOS, D_OFFSET, D_RAND = range(9)
N_DCOEF = 9

# Cached on disk: only the first run on a machine pays the compile.
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


def pack_params(p: VehicleParams) -> FloatArray:
    """Flatten ``p`` into the array the kernels read (:data:`PARAMS`). Shape (N_PARAMS,)."""
    rb, lin, quad = p.rigid_body, p.linear, p.quadratic
    y_ur, n_ur, z_uq_b, m_uq_b = body_lift_rate_terms(p)
    body, wing = p.body_lift, p.wing_lift
    pr, rd, ps, rm = p.propeller, p.rudder, p.pitch_shifter, p.roll_masses
    out = PARAMS.pack(
        {
            "m_inv": np.asarray(p.mass_matrix_inv).ravel(),
            "m_a": added_mass_matrix(p).ravel(),
            "mass": rb.mass_kg, "ixx": rb.Ixx_kg_m2, "iyy": rb.Iyy_kg_m2, "izz": rb.Izz_kg_m2,
            "r_g": rb.r_g_m, "r_b": rb.r_b_m, "weight": rb.weight_N, "buoyancy": rb.buoyancy_N,
            "x_u": lin.X_u, "y_v": lin.Y_v, "z_w": lin.Z_w,
            "k_p": lin.K_p, "m_q": lin.M_q, "n_r": lin.N_r,
            "x_uu": quad.X_uabsu, "y_vv": quad.Y_vabsv, "z_ww": quad.Z_wabsw,
            "k_pp": quad.K_pabsp, "m_qq": quad.M_qabsq, "n_rr": quad.N_rabsr,
            "n_vv": quad.N_vabsv, "m_ww": quad.M_wabsw, "y_rr": quad.Y_rabsr, "z_qq": quad.Z_qabsq,
            "y_uv": body.Y_uv, "y_ur": y_ur, "n_uv": body.N_uv, "n_ur": n_ur,
            "z_uw": body.Z_uw + wing.Z_uw, "z_uq": z_uq_b + wing.Z_uq,
            "m_uw": body.M_uw + wing.M_uw, "m_uq": m_uq_b + wing.M_uq,
            "thrust_fwd": pr.thrust_forward_max_N, "thrust_rev": pr.thrust_reverse_max_N,
            "k_per_t": pr.roll_torque_per_thrust_m, "thrust_tau": pr.time_constant_s,
            "rudder_max": rd.angle_max_rad, "y_uud": rd.Y_uudelta, "rudder_lever": rd.lever_m,
            "x_uudd": rd.X_uudeltadelta, "rudder_rate": rd.rate_max_rad_s,
            "rudder_bw": rd.bandwidth_rad_s,
            "shifter_mass": ps.mass_kg, "shifter_stroke": ps.stroke_m,
            "shifter_rate": ps.rate_max_m_s, "shifter_bw": ps.bandwidth_rad_s,
            "roll_moment": rm.count * rm.mass_kg * rm.eccentricity_m,
            "roll_max": rm.angle_max_rad, "roll_rate": rm.rate_max_rad_s,
            "roll_bw": rm.bandwidth_rad_s,
        }
    )  # fmt: skip
    out.setflags(write=False)
    return out


@_jit
def centre_of_gravity(shifter_m: float, roll_rad: float, p: FloatArray, out: FloatArray) -> None:
    """r_g for the actuator positions (see hydrodynamics.centre_of_gravity). out: (3,)."""
    m = p[P_MASS]
    out[0] = p[P_RG] + p[P_S_MASS] * shifter_m / m
    out[1] = p[P_RG + 1] + p[P_R_MOMENT] * math.sin(roll_rad) / m
    out[2] = p[P_RG + 2] + p[P_R_MOMENT] * (math.cos(roll_rad) - 1.0) / m


@_jit
def restoring(eta: FloatArray, r_g: FloatArray, p: FloatArray, out: FloatArray) -> None:
    """g(eta) of Fossen eq. 4.6 into ``out`` (6,)."""
    w, b = p[P_W], p[P_B]
    sphi, cphi = math.sin(eta[3]), math.cos(eta[3])
    sth, cth = math.sin(eta[4]), math.cos(eta[4])
    mx = r_g[0] * w - p[P_RB] * b
    my = r_g[1] * w - p[P_RB + 1] * b
    mz = r_g[2] * w - p[P_RB + 2] * b
    out[0] = (w - b) * sth
    out[1] = -(w - b) * cth * sphi
    out[2] = -(w - b) * cth * cphi
    out[3] = -my * cth * cphi + mz * cth * sphi
    out[4] = mz * sth + mx * cth * cphi
    out[5] = -mx * cth * sphi - my * sth


@_jit
def damping_force(nu: FloatArray, p: FloatArray, out: FloatArray) -> None:
    """D(nu) nu into ``out`` (6,): minus the linear, quadratic and lift forces."""
    u, v, w, pr, q, r = nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]
    au = abs(u)
    out[0] = -(p[P_XU] + p[P_XUU] * au) * u
    out[1] = (
        -(p[P_YV] + p[P_YVV] * abs(v) + p[P_YUV] * au) * v - (p[P_YRR] * abs(r) + p[P_YUR] * au) * r
    )
    out[2] = (
        -(p[P_ZW] + p[P_ZWW] * abs(w) + p[P_ZUW] * au) * w - (p[P_ZQQ] * abs(q) + p[P_ZUQ] * au) * q
    )
    out[3] = -(p[P_KP] + p[P_KPP] * abs(pr)) * pr
    out[4] = (
        -(p[P_MWW] * abs(w) + p[P_MUW] * au) * w - (p[P_MQ] + p[P_MQQ] * abs(q) + p[P_MUQ] * au) * q
    )
    out[5] = (
        -(p[P_NVV] * abs(v) + p[P_NUV] * au) * v - (p[P_NR] + p[P_NRR] * abs(r) + p[P_NUR] * au) * r
    )


@_jit
def coriolis_rigid_body_force(nu: FloatArray, p: FloatArray, out: FloatArray) -> None:
    """C_RB(nu) nu into ``out`` (6,), linear-velocity-independent form (Fossen eq. 3.60)."""
    m = p[P_MASS]
    u, v, w, pr, q, r = nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]
    xg, yg, zg = p[P_RG], p[P_RG + 1], p[P_RG + 2]
    # w x nu1
    c0, c1, c2 = q * w - r * v, r * u - pr * w, pr * v - q * u
    # rg x w, then w x (rg x w)
    a0, a1, a2 = yg * r - zg * q, zg * pr - xg * r, xg * q - yg * pr
    b0, b1, b2 = q * a2 - r * a1, r * a0 - pr * a2, pr * a1 - q * a0
    out[0] = m * (c0 - b0)
    out[1] = m * (c1 - b1)
    out[2] = m * (c2 - b2)
    # m rg x (w x nu1) - (I w) x w
    iw0, iw1, iw2 = p[P_IXX] * pr, p[P_IYY] * q, p[P_IZZ] * r
    out[3] = m * (yg * c2 - zg * c1) - (iw1 * r - iw2 * q)
    out[4] = m * (zg * c0 - xg * c2) - (iw2 * pr - iw0 * r)
    out[5] = m * (xg * c1 - yg * c0) - (iw0 * q - iw1 * pr)


@_jit
def coriolis_added_force(nu: FloatArray, p: FloatArray, out: FloatArray) -> None:
    """C_A(nu) nu into ``out`` (6,) (Fossen eq. 6.43): [-a x nu2, -a x nu1 - b x nu2]."""
    a0 = a1 = a2 = b0 = b1 = b2 = 0.0
    for j in range(6):
        a0 += p[P_MA + j] * nu[j]
        a1 += p[P_MA + 6 + j] * nu[j]
        a2 += p[P_MA + 12 + j] * nu[j]
        b0 += p[P_MA + 18 + j] * nu[j]
        b1 += p[P_MA + 24 + j] * nu[j]
        b2 += p[P_MA + 30 + j] * nu[j]
    u, v, w, pr, q, r = nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]
    out[0] = -(a1 * r - a2 * q)
    out[1] = -(a2 * pr - a0 * r)
    out[2] = -(a0 * q - a1 * pr)
    out[3] = -(a1 * w - a2 * v) - (b1 * r - b2 * q)
    out[4] = -(a2 * u - a0 * w) - (b2 * pr - b0 * r)
    out[5] = -(a0 * v - a1 * u) - (b0 * q - b1 * pr)


@_jit
def _uniform(seed: np.int64, k: np.int64, channel: np.int64) -> float:
    """Counter-based uniform draw on [-1, 1): splitmix64 of (seed, k, channel)."""
    z = np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(k) * np.uint64(6)
    z = z + np.uint64(channel)
    z = z + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return float(z >> np.uint64(11)) * (2.0 / 9007199254740992.0) - 1.0


@_jit
def disturbance(t: float, coef: FloatArray, hold_s: float, seed: np.int64, out: FloatArray) -> None:
    """tau_d(t) of paper eq. 57/58 into ``out`` (6,); the random term is held for ``hold_s``."""
    k = np.int64(math.floor(t / hold_s + 1e-9)) if hold_s > 0.0 else np.int64(0)
    for i in range(6):
        c = coef[i]
        val = c[D_ASIN] * math.sin(c[D_WSIN] * t + c[D_PHSIN])
        val += c[D_ACOS] * math.cos(c[D_WCOS] * t + c[D_PHCOS]) + c[D_OFFSET]
        if c[D_RAND] != 0.0:
            val += c[D_RAND] * _uniform(seed, k, np.int64(i))
        out[i] = c[D_GAIN] * val


@_jit
def _servo(target: float, position: float, bandwidth: float, rate_max: float) -> float:
    rate = bandwidth * (target - position)
    return min(max(rate, -rate_max), rate_max)


@_jit
def derivative(
    x: FloatArray,
    targets: FloatArray,
    tau_d: FloatArray,
    current_n: FloatArray,
    p: FloatArray,
    dx: FloatArray,
    work: FloatArray,
    r_nb: FloatArray,
) -> None:
    """Plant state derivative into ``dx`` (16,); ``work`` (10, 6) and ``r_nb`` (3, 3) scratch.

    M nu_dot = tau - tau_d - C_RB(nu) nu - C_A(nu_r) nu_r - D(nu_r) nu_r - g(eta)
    - M_A [omega x v_c,b; 0], nu_r = nu - [R_nb^T v_c,n; 0], eta_dot = J(eta) nu.
    """
    eta, nu = x[ETA], x[NU]
    sphi, cphi = math.sin(eta[3]), math.cos(eta[3])
    sth, cth = math.sin(eta[4]), math.cos(eta[4])
    u, v, w, pr, q, r = nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]
    rotation_nb_into(eta[3], eta[4], eta[5], r_nb)
    for i in range(3):
        dx[X_ETA + i] = r_nb[i, 0] * u + r_nb[i, 1] * v + r_nb[i, 2] * w
    dx[X_ETA + 3] = pr + (sphi * q + cphi * r) * sth / cth
    dx[X_ETA + 4] = cphi * q - sphi * r
    dx[X_ETA + 5] = (sphi * q + cphi * r) / cth

    # Current in body axes (R_nb^T v_c,n) and the relative velocity.
    vc0 = r_nb[0, 0] * current_n[0] + r_nb[1, 0] * current_n[1] + r_nb[2, 0] * current_n[2]
    vc1 = r_nb[0, 1] * current_n[0] + r_nb[1, 1] * current_n[1] + r_nb[2, 1] * current_n[2]
    vc2 = r_nb[0, 2] * current_n[0] + r_nb[1, 2] * current_n[1] + r_nb[2, 2] * current_n[2]
    nu_r = work[0]
    nu_r[0], nu_r[1], nu_r[2] = u - vc0, v - vc1, w - vc2
    nu_r[3], nu_r[4], nu_r[5] = pr, q, r

    # Actuator forces (Remark 2 of the paper: T_prop, delta_R; x_G, y_G act through g).
    thrust, delta = x[X_THRUST], x[X_RUDDER]
    ur = nu_r[0]
    uu = ur * abs(ur)
    y_rudder = p[P_Y_UUD] * uu * delta
    tau = work[1]
    tau[:] = 0.0
    tau[0] = thrust + p[P_X_UUDD] * uu * delta * delta
    tau[1] = y_rudder
    tau[3] = p[P_K_PER_T] * thrust
    tau[5] = -p[P_D_LEVER] * y_rudder

    r_g = work[2, 0:3]
    centre_of_gravity(x[X_SHIFTER], x[X_ROLLMASS], p, r_g)
    f_crb, f_ca, f_d, f_g = work[3], work[4], work[5], work[6]
    coriolis_rigid_body_force(nu, p, f_crb)
    coriolis_added_force(nu_r, p, f_ca)
    damping_force(nu_r, p, f_d)
    restoring(eta, r_g, p, f_g)

    # d/dt (v_c,b) = -omega x v_c,b, so nu_r_dot = nu_dot + [omega x v_c,b; 0].
    wv = work[7]
    wv[0], wv[1], wv[2] = q * vc2 - r * vc1, r * vc0 - pr * vc2, pr * vc1 - q * vc0
    rhs = work[8]
    for i in range(6):
        acc = tau[i] - tau_d[i] - f_crb[i] - f_ca[i] - f_d[i] - f_g[i]
        for j in range(3):
            acc -= p[P_MA + 6 * i + j] * wv[j]
        rhs[i] = acc
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc += p[P_MINV + 6 * i + j] * rhs[j]
        dx[X_NU + i] = acc

    dx[X_THRUST] = (targets[0] - thrust) / p[P_T_TAU]
    dx[X_RUDDER] = _servo(targets[1], delta, p[P_D_BW], p[P_D_RATE])
    dx[X_SHIFTER] = _servo(targets[2], x[X_SHIFTER], p[P_S_BW], p[P_S_RATE])
    dx[X_ROLLMASS] = _servo(targets[3], x[X_ROLLMASS], p[P_R_BW], p[P_R_RATE])


@_jit
def rk4(
    x0: FloatArray,
    targets: FloatArray,
    t0: float,
    dt: float,
    n_sub: int,
    p: FloatArray,
    dcoef: FloatArray,
    dhold: float,
    dseed: np.int64,
    current_n: FloatArray,
) -> FloatArray:
    """Advance the plant from t0 to t0 + dt in ``n_sub`` classical RK4 steps. Returns x (16,)."""
    h = dt / n_sub
    x = x0.copy()
    k1 = np.empty(N_STATE)
    k2 = np.empty(N_STATE)
    k3 = np.empty(N_STATE)
    k4 = np.empty(N_STATE)
    xs = np.empty(N_STATE)
    tau_d = np.empty(6)
    work = np.empty((10, 6))
    r_nb = np.empty((3, 3))
    for s in range(n_sub):
        t = t0 + s * h
        disturbance(t, dcoef, dhold, dseed, tau_d)
        derivative(x, targets, tau_d, current_n, p, k1, work, r_nb)
        for i in range(N_STATE):
            xs[i] = x[i] + 0.5 * h * k1[i]
        disturbance(t + 0.5 * h, dcoef, dhold, dseed, tau_d)
        derivative(xs, targets, tau_d, current_n, p, k2, work, r_nb)
        for i in range(N_STATE):
            xs[i] = x[i] + 0.5 * h * k2[i]
        derivative(xs, targets, tau_d, current_n, p, k3, work, r_nb)
        for i in range(N_STATE):
            xs[i] = x[i] + h * k3[i]
        disturbance(t + h, dcoef, dhold, dseed, tau_d)
        derivative(xs, targets, tau_d, current_n, p, k4, work, r_nb)
        for i in range(N_STATE):
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return x


CMD_OK, CMD_CLIPPED, CMD_REJECTED = 0, 1, 2


@_jit
def command_targets(command: FloatArray, p: FloatArray, out: FloatArray) -> None:
    """Physical set-points for a normalized command within [-1, 1] (vehicle_sim.actuators)."""
    c0 = command[0]
    out[0] = c0 * (p[P_T_FWD] if c0 >= 0.0 else p[P_T_REV])
    out[1] = command[1] * p[P_D_MAX]
    out[2] = command[2] * p[P_S_STROKE]
    out[3] = math.asin(command[3] * math.sin(p[P_R_MAX]))


@_jit
def plant_step(
    x0: FloatArray,
    command: FloatArray,
    previous: FloatArray,
    t0: float,
    dt: float,
    n_sub: int,
    p: FloatArray,
    dcoef: FloatArray,
    dhold: float,
    dseed: np.int64,
    current_n: FloatArray,
) -> tuple[FloatArray, FloatArray, int]:
    """Check a normalized command (clip, or reject NaN/inf and hold ``previous``), then RK4.

    Returns (x (16,), the command applied (4,), CMD_OK | CMD_CLIPPED | CMD_REJECTED).
    """
    applied = np.empty(4)
    status = CMD_OK
    for i in range(4):
        if not math.isfinite(command[i]):
            status = CMD_REJECTED
    if status == CMD_REJECTED:
        applied[:] = previous
    else:
        for i in range(4):
            c = min(max(command[i], -1.0), 1.0)
            if c != command[i]:
                status = CMD_CLIPPED
            applied[i] = c
    targets = np.empty(4)
    command_targets(applied, p, targets)
    x = rk4(x0, targets, t0, dt, n_sub, p, dcoef, dhold, dseed, current_n)
    return x, applied, status


@_jit
def disturbance_series(
    times: FloatArray, coef: FloatArray, hold_s: float, seed: np.int64
) -> FloatArray:
    """tau_d at each of ``times`` (n,), as rows of an (n, 6) array."""
    out = np.empty((times.shape[0], 6))
    for k in range(times.shape[0]):
        disturbance(times[k], coef, hold_s, seed, out[k])
    return out
