"""The 6-DOF AUV model in matrix form (Fossen 2011, ch. 6-8; paper eq. 19).

    M nu_dot + C(nu) nu + D(nu) nu + g(eta) + tau_d = tau

These are the plain, readable reference implementations: the controller uses them with its
nominal parameters, and the tests check the compiled kernels of :mod:`auv_core.kernels`
against them. Every function takes the parameters explicitly and returns new arrays.

Modelling choices (docs/model.md has the reasoning):

* M_RB uses the CG with the actuators centred (``rigid_body.r_g_m``), so M is constant; the
  moving masses shift the CG by at most 1.5 cm and enter through g(eta), where their effect
  is first order.
* C_RB(nu) is the linear-velocity-independent form (Fossen eq. 3.60), so that with an
  irrotational current the rigid-body terms stay in ground velocity and the hydrodynamic terms
  use the relative velocity (Fossen Property 8.1).
* Lift terms use |u| in place of u: identical in forward motion, and they can never feed energy
  into the vehicle when it backs up.
* The body lift is a lift force at one point, x_cp = N_uv / Y_uv, acting on the local
  cross-flow velocity there; this reproduces the published Y_uv, N_uv, Z_uw, M_uw and adds the
  rate terms that make it dissipative (Y_ur = N_uv, N_ur = N_uv^2 / Y_uv, likewise in pitch).
"""

from __future__ import annotations

import math

import numpy as np

from auv_core.kinematics import FloatArray
from auv_core.vehicle import VehicleParams


def skew(a: FloatArray) -> FloatArray:
    """S(a) with S(a) b = a x b. Shape (3, 3)."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def rigid_body_mass_matrix(p: VehicleParams) -> FloatArray:
    """M_RB about the body origin with the nominal CG (Fossen eq. 3.44). Shape (6, 6)."""
    rb = p.rigid_body
    m = rb.mass_kg
    s_rg = skew(np.asarray(rb.r_g_m))
    out = np.zeros((6, 6))
    out[:3, :3] = m * np.eye(3)
    out[:3, 3:] = -m * s_rg
    out[3:, :3] = m * s_rg
    out[3:, 3:] = np.diag([rb.Ixx_kg_m2, rb.Iyy_kg_m2, rb.Izz_kg_m2])
    return out


def added_mass_matrix(p: VehicleParams) -> FloatArray:
    """M_A = -[hydrodynamic added-mass derivatives], symmetric (Fossen eq. 6.56). Shape (6, 6)."""
    a = p.added_mass
    out = -np.diag([a.X_udot, a.Y_vdot, a.Z_wdot, a.K_pdot, a.M_qdot, a.N_rdot])
    out[1, 5] = out[5, 1] = -a.Y_rdot
    out[2, 4] = out[4, 2] = -a.Z_qdot
    return out


def mass_matrix(p: VehicleParams) -> FloatArray:
    """M = M_RB + M_A. Shape (6, 6)."""
    return rigid_body_mass_matrix(p) + added_mass_matrix(p)


def coriolis_rigid_body(p: VehicleParams, nu: FloatArray) -> FloatArray:
    """C_RB(nu), independent of the linear velocity (Fossen eq. 3.60). Shape (6, 6)."""
    rb = p.rigid_body
    m = rb.mass_kg
    w = np.asarray(nu[3:], dtype=np.float64)
    s_w = skew(w)
    s_rg = skew(np.asarray(rb.r_g_m))
    inertia = np.diag([rb.Ixx_kg_m2, rb.Iyy_kg_m2, rb.Izz_kg_m2])
    out = np.zeros((6, 6))
    out[:3, :3] = m * s_w
    out[:3, 3:] = -m * s_w @ s_rg
    out[3:, :3] = m * s_rg @ s_w
    out[3:, 3:] = -skew(inertia @ w)
    return out


def coriolis_added(p: VehicleParams, nu: FloatArray) -> FloatArray:
    """C_A(nu), skew-symmetric (Fossen eq. 6.43). Shape (6, 6)."""
    ma = added_mass_matrix(p)
    nu = np.asarray(nu, dtype=np.float64)
    a = ma[:3, :3] @ nu[:3] + ma[:3, 3:] @ nu[3:]
    b = ma[3:, :3] @ nu[:3] + ma[3:, 3:] @ nu[3:]
    out = np.zeros((6, 6))
    out[:3, 3:] = -skew(a)
    out[3:, :3] = -skew(a)
    out[3:, 3:] = -skew(b)
    return out


def coriolis(p: VehicleParams, nu: FloatArray) -> FloatArray:
    """C(nu) = C_RB(nu) + C_A(nu). Shape (6, 6)."""
    return coriolis_rigid_body(p, nu) + coriolis_added(p, nu)


def body_lift_rate_terms(p: VehicleParams) -> tuple[float, float, float, float]:
    """(Y_ur, N_ur, Z_uq, M_uq) implied by the point-lift model of the hull (module docstring)."""
    b = p.body_lift
    y_ur = b.N_uv
    n_ur = b.N_uv**2 / b.Y_uv if b.Y_uv != 0.0 else 0.0
    z_uq = b.M_uw
    m_uq = b.M_uw**2 / b.Z_uw if b.Z_uw != 0.0 else 0.0
    return y_ur, n_ur, z_uq, m_uq


def damping(p: VehicleParams, nu: FloatArray) -> FloatArray:
    """D(nu): linear, quadratic (with cross-flow) and lift terms, so D(nu) nu = -F_hydro.

    Shape (6, 6). With the published AUV2000 numbers nu^T D(nu) nu >= 0 for every nu.
    """
    lin, quad = p.linear, p.quadratic
    body, wing = p.body_lift, p.wing_lift
    y_ur, n_ur, z_uq_b, m_uq_b = body_lift_rate_terms(p)
    u, v, w, pr, q, r = (float(x) for x in nu)
    au = abs(u)
    out = np.zeros((6, 6))
    out[0, 0] = -(lin.X_u + quad.X_uabsu * au)
    out[1, 1] = -(lin.Y_v + quad.Y_vabsv * abs(v) + body.Y_uv * au)
    out[1, 5] = -(quad.Y_rabsr * abs(r) + y_ur * au)
    out[2, 2] = -(lin.Z_w + quad.Z_wabsw * abs(w) + (body.Z_uw + wing.Z_uw) * au)
    out[2, 4] = -(quad.Z_qabsq * abs(q) + (z_uq_b + wing.Z_uq) * au)
    out[3, 3] = -(lin.K_p + quad.K_pabsp * abs(pr))
    out[4, 2] = -(quad.M_wabsw * abs(w) + (body.M_uw + wing.M_uw) * au)
    out[4, 4] = -(lin.M_q + quad.M_qabsq * abs(q) + (m_uq_b + wing.M_uq) * au)
    out[5, 1] = -(quad.N_vabsv * abs(v) + body.N_uv * au)
    out[5, 5] = -(lin.N_r + quad.N_rabsr * abs(r) + n_ur * au)
    return out


def centre_of_gravity(p: VehicleParams, shifter_m: float, roll_angle_rad: float) -> FloatArray:
    """r_g = [x_G, y_G, z_G] for a pitch-shifter position and a roll-mass angle. Shape (3,).

    The shifter mass moves along x; the roll masses swing on a radius about the x axis,
    hanging straight down (+z) at zero angle, so turning them also raises the CG slightly.
    """
    rb, rm = p.rigid_body, p.roll_masses
    m = rb.mass_kg
    moment = rm.count * rm.mass_kg * rm.eccentricity_m
    return np.array(
        [
            rb.r_g_m[0] + p.pitch_shifter.mass_kg * shifter_m / m,
            rb.r_g_m[1] + moment * math.sin(roll_angle_rad) / m,
            rb.r_g_m[2] + moment * (math.cos(roll_angle_rad) - 1.0) / m,
        ]
    )


def restoring(p: VehicleParams, eta: FloatArray, r_g: FloatArray | None = None) -> FloatArray:
    """g(eta) for a CG at ``r_g`` (default: actuators centred) (Fossen eq. 4.6). Shape (6,)."""
    rb = p.rigid_body
    xg, yg, zg = rb.r_g_m if r_g is None else (float(r_g[0]), float(r_g[1]), float(r_g[2]))
    xb, yb, zb = rb.r_b_m
    weight, buoy = rb.weight_N, rb.buoyancy_N
    phi, theta = float(eta[3]), float(eta[4])
    sphi, cphi = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    wb = weight - buoy
    return np.array(
        [
            wb * sth,
            -wb * cth * sphi,
            -wb * cth * cphi,
            -(yg * weight - yb * buoy) * cth * cphi + (zg * weight - zb * buoy) * cth * sphi,
            (zg * weight - zb * buoy) * sth + (xg * weight - xb * buoy) * cth * cphi,
            -(xg * weight - xb * buoy) * cth * sphi - (yg * weight - yb * buoy) * sth,
        ]
    )


def potential_energy(p: VehicleParams, eta: FloatArray, r_g: FloatArray | None = None) -> float:
    """Gravity plus buoyancy potential (J), zero at the surface with the vehicle level.

    Its gradient through the kinematics is g(eta): d/dt V = g(eta)^T nu.
    """
    from auv_core.kinematics import rotation_nb

    rb = p.rigid_body
    r_g = np.asarray(rb.r_g_m if r_g is None else r_g, dtype=np.float64)
    r_b = np.asarray(rb.r_b_m, dtype=np.float64)
    down = rotation_nb(float(eta[3]), float(eta[4]), float(eta[5]))[2]
    z = float(eta[2])
    return -rb.weight_N * (z + down @ r_g) + rb.buoyancy_N * (z + down @ r_b)


def kinetic_energy(p: VehicleParams, nu: FloatArray) -> float:
    """T = 1/2 nu^T M nu (J)."""
    nu = np.asarray(nu, dtype=np.float64)
    return 0.5 * float(nu @ p.mass_matrix @ nu)
