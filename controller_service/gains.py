"""The controller's typed configuration: gains (Table 1 and 2 of the paper) and guidance limits.

The one declaration of every gain: each field below carries its default, sign, upper bound,
unit, description, MAVLink parameter key and whether a change needs a rebuild. The shipped
gains are those defaults (:func:`shipped_gains`); the parameter table, ``docs/parameters.md``
and the reference file ``data/gains.toml`` are generated from them
(``python -m controller_service.parameters``). A gains file given with ``--gains`` is checked
at the edge: every key required (or ``extends = "default"`` and only what changes), no unknown
key, every value finite and in its sign. Vectors are per DOF.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, fields
from functools import cache
from pathlib import Path
from typing import Any

from auv_core.config import (
    NONNEG,
    POS,
    ConfigError,
    build_section,
    choice,
    flag,
    num,
    table_at,
    vec,
)

V6 = tuple[float, float, float, float, float, float]
V3 = tuple[float, float, float]

METHODS = ("aftfontsmc", "method1", "method2", "method3", "remus")
#: The methods of the paper (its Table 3); "remus" is the project's practitioner's baseline.
PAPER_METHODS = METHODS[:4]


# Upper bounds of the gains as MAVLink parameters (controller_service/parameters.py), by kind
# of quantity: engineering sanity limits, far above any tuning that makes sense and low enough
# that a slipped digit is refused. The lower bound is each field's sign.
# Outer-loop gains (1/s): the paper uses 0.1-1; the outer loop must stay well below the inner.
_HI_OUTER = 10.0
# Inner-loop and baseline surface gains: at the 100 Hz control rate a rate gain beyond
# 1/dt = 100 1/s cannot be realized by the discrete loop (the paper's are 0.5-5).
_HI_GAIN = 100.0
# Integers of the exponent ratios m1/m2, p1/p2, z1/z2, h1/h2 (paper: 3-11); only ratios matter.
_HI_EXPONENT = 100.0
# Baseline exponents z1, z2, gamma1, q1 (paper: 0.64-3.8); |e|^k with k > 10 is numerically empty.
_HI_POWER = 10.0
# Force-like gains (N, N m): two orders of magnitude above the 100 N thrust limit.
_HI_FORCE = 1e4
# Speeds (m/s): the bound the mission protocol puts on DO_CHANGE_SPEED, 3x the AUV2000's 1.5.
_HI_SPEED = 5.0
# Body rates (rad/s): 15x the default 0.2 rad/s, far beyond what the fins can turn.
_HI_RATE = 3.0
# Pitch (rad): below pi/2, where the Euler-angle kinematics are singular.
_HI_PITCH = 1.5
# Time constants (s): a longer nu_c derivative filter makes tau_eq's feed-forward meaningless.
_HI_TIME = 10.0
# Widths, regularizers, dead zones and clamps: generous multiples of the shipped values.
_HI_WIDTH = 100.0
_HI_SMALL = 10.0
_HI_CLAMP = 1e3
# Shares of an actuator's limit (guidance.*_fraction): at most all of it.
_HI_FRACTION = 1.0


class GainsError(ConfigError):
    """A gains file is malformed; the message names the file and the key.

    A cross-check between fields also carries them as data: ``keys``, the (section, field)
    pairs it is about, and ``template``, the message after the file with ``{0}``, ``{1}``, ...
    where their names go (so the parameter table can name them by their ids).
    """

    def __init__(
        self, message: str, *, template: str = "", keys: tuple[tuple[str, str], ...] = ()
    ) -> None:
        super().__init__(message)
        self.template = template
        self.keys = keys


def _cross_check(source: str, template: str, *keys: tuple[str, str]) -> GainsError:
    """The GainsError of a cross-check on ``keys``: ``template`` with their dotted names."""
    names = [f"{section}.{name}" for section, name in keys]
    return GainsError(f"{source}: {template.format(*names)}", template=template, keys=keys)


@dataclass(frozen=True)
class Kinematic:
    """Outer loop, eq. 26-28 (Table 1)."""

    kappa_eta: V6 = vec(
        6,
        POS,
        key="KETA",
        hi=_HI_OUTER,
        on="eta",
        text="outer gain kappa_eta, eq. 26-28",
        unit="1/s",
        default=(0.5, 0.5, 0.5, 1.0, 1.0, 1.0),
    )
    kappa_s: V6 = vec(
        6,
        POS,
        key="KS",
        hi=_HI_OUTER,
        on="eta",
        text="outer sliding gain kappa_s, eq. 28",
        unit="1/s",
        default=(0.1, 0.1, 0.1, 0.1, 0.1, 0.1),
    )
    rho_s: V6 = vec(
        6,
        NONNEG,
        key="RHO",
        hi=_HI_OUTER,
        on="eta",
        text="outer robust gain rho_s, eq. 28",
        default=(0.5, 0.5, 0.5, 0.5, 0.5, 0.5),
    )
    omega_s: V6 = vec(
        6,
        POS,
        key="OMG",
        slot="omega_s",
        hi=_HI_WIDTH,
        on="eta",
        text="outer tanh width Omega_s, eq. 28",
        default=(1.0, 1.0, 1.0, 1.0, 1.0, 1.0),
    )


@dataclass(frozen=True)
class Fontsm:
    """FoNTSM manifold, eq. 31 (Table 1)."""

    alpha: float = num(
        POS,
        key="ALPHA",
        hi=1.0,
        hi_open=True,
        rebuild=True,
        text="fractional order alpha, eq. 31 (rebuilds)",
        default=0.5,
    )
    m1: float = num(
        POS, key="M1", hi=_HI_EXPONENT, text="exponent m1 of sig^(m1/m2), eq. 31", default=5.0
    )
    m2: float = num(
        POS, key="M2", hi=_HI_EXPONENT, text="exponent m2 of sig^(m1/m2), eq. 31", default=3.0
    )
    p1: float = num(
        POS, key="P1", hi=_HI_EXPONENT, text="exponent p1 of sig^(p1/p2), eq. 31", default=11.0
    )
    p2: float = num(
        POS, key="P2", hi=_HI_EXPONENT, text="exponent p2 of sig^(p1/p2), eq. 31", default=3.0
    )
    X1: V6 = vec(
        6,
        POS,
        key="X1",
        slot="X1",
        hi=_HI_GAIN,
        on="nu",
        text="manifold gain X1, eq. 31",
        default=(1.5, 1.5, 1.5, 2.0, 2.0, 2.0),
    )
    X2: V6 = vec(
        6,
        POS,
        key="X2",
        slot="X2",
        hi=_HI_GAIN,
        on="nu",
        text="manifold gain X2, eq. 31",
        default=(3.0, 3.0, 3.0, 3.0, 3.0, 3.0),
    )


@dataclass(frozen=True)
class Reaching:
    """Reaching law eq. 40 and the switching control eq. 42 (Table 1)."""

    z1: float = num(
        POS, key="Z1", hi=_HI_EXPONENT, text="exponent z1 of sig^(z1/z2), eq. 40", default=5.0
    )
    z2: float = num(
        POS, key="Z2", hi=_HI_EXPONENT, text="exponent z2 of sig^(z1/z2), eq. 40", default=3.0
    )
    h1: float = num(
        POS, key="H1", hi=_HI_EXPONENT, text="exponent h1 of sig^(h1/h2), eq. 40", default=7.0
    )
    h2: float = num(
        POS, key="H2", hi=_HI_EXPONENT, text="exponent h2 of sig^(h1/h2), eq. 40", default=3.0
    )
    X3: V6 = vec(
        6,
        POS,
        key="X3",
        slot="X3",
        hi=_HI_GAIN,
        on="nu",
        text="reaching gain X3, eq. 40",
        default=(3.0, 3.0, 3.0, 5.0, 5.0, 5.0),
    )
    X4: V6 = vec(
        6,
        POS,
        key="X4",
        slot="X4",
        hi=_HI_GAIN,
        on="nu",
        text="reaching gain X4, eq. 40",
        default=(3.0, 3.0, 3.0, 4.0, 4.0, 4.0),
        note='printed as a second "X2" in Table 1',
    )
    delta_s: float = num(
        POS,
        key="DELTA",
        slot="delta_s",
        hi=_HI_SMALL,
        text="unit-vector regularizer delta_s, eq. 42",
        default=0.01,
        note='not given in the paper: "a small positive constant"',
    )


@dataclass(frozen=True)
class Adaptive:
    """Fractional adaptive law eq. 43 and the dead zone of Remark 10."""

    phi: V3 = vec(
        3,
        NONNEG,
        key="PHI",
        slot="phi",
        hi=_HI_SMALL,
        text="adaptation rate phi_k, eq. 43",
        default=(0.03, 0.03, 0.03),
        note="Table 1, phi_xi for xi = 0, 1, 2",
    )
    lam0: V3 = vec(
        3,
        NONNEG,
        key="LAM0",
        slot="lam0",
        hi=_HI_FORCE,
        text="initial estimate lam_k(0), eq. 43",
        default=(0.0, 0.0, 0.0),
        note="initial estimates: not given in the paper",
    )
    dead_zone: float = num(
        NONNEG,
        key="DZONE",
        slot="dead_zone",
        hi=_HI_WIDTH,
        text="dead zone on |sigma|, Remark 10",
        default=0.01,
        note="Remark 10's threshold: not given in the paper",
    )


@dataclass(frozen=True)
class Guidance:
    """How the underactuated sway and heave errors are removed (docs/paper_notes.md)."""

    mode: str = choice(
        "velocity",
        "literal",
        key="MODE",
        rebuild=True,
        text="guidance 0 velocity, 1 literal (rebuilds)",
        default="velocity",
        note='"velocity" (default) or "literal" (eq. 28 as printed)',
    )
    position_gain_scale: float = num(
        POS,
        key="PSCALE",
        hi=_HI_SMALL,
        text="scale of the outer gains on x, y, z",
        default=0.3,
        note="multiplies kappa_eta, kappa_s, rho_s for x, y, z",
    )
    max_correction_m_s: float = num(
        POS,
        key="MAXCORR",
        slot="max_correction",
        hi=_HI_SPEED,
        text="bound on |v_c - p_d_dot|",
        unit="m/s",
        default=0.5,
        note="|v_c - p_d_dot| bound",
    )
    u_min_m_s: float = num(
        NONNEG,
        key="UMIN",
        slot="u_min",
        hi=_HI_SPEED,
        text="lowest commanded surge u_c",
        unit="m/s",
        default=0.0,
    )
    u_max_m_s: float = num(
        POS,
        key="UMAX",
        slot="u_max",
        hi=_HI_SPEED,
        text="highest commanded surge u_c",
        unit="m/s",
        default=1.5,
    )
    rate_max_rad_s: float = num(
        POS,
        key="RATEMAX",
        slot="rate_max",
        hi=_HI_RATE,
        text="bound on commanded p, q, r",
        unit="rad/s",
        default=0.2,
        note="|p_c|, |q_c|, |r_c|",
    )
    theta_max_rad: float = num(
        POS, key="THETAMAX", hi=_HI_PITCH, text="bound on commanded pitch", unit="rad", default=0.5
    )
    integral_limit: V6 = vec(
        6,
        POS,
        key="ILIM",
        slot="integral_limit",
        hi=_HI_CLAMP,
        on="eta",
        text="clamp on the integral of eta_tilde",
        default=(5.0, 5.0, 5.0, 0.5, 0.5, 0.5),
        note="|integral of eta_tilde| (m s, rad s)",
    )
    nu_c_dot_filter_s: float = num(
        POS,
        key="NUCD_TAU",
        slot="nu_c_dot_filter",
        hi=_HI_TIME,
        text="nu_c derivative filter time constant",
        unit="s",
        default=0.1,
        note="time constant of the filtered derivative of nu_c",
    )
    anti_windup: bool = flag(
        key="ANTIWINDUP",
        slot="anti_windup",
        text="freeze integrals of saturated rows (0/1)",
        default=True,
        note="freeze sigma's fractional integrals while saturated",
    )
    # The actuators' authority (docs/paper_notes.md, section 8); a fraction of 0 turns its
    # shaping off (the loop of section 3).
    pitch_hold_fraction: float = num(
        NONNEG,
        key="PHOLD",
        hi=_HI_FRACTION,
        text="shifter moment share for steady theta_c, 0 off",
        default=0.5,
        note="|theta_c| <= asin(f m_s g stroke / (W BG)): 28 deg",
    )
    pitch_accel_fraction: float = num(
        NONNEG,
        key="PACC",
        hi=_HI_FRACTION,
        text="shifter moment share to stop pitch, 0 off",
        default=0.3,
        note="pitch stopped at f m_s g stroke / M_qq: 0.048 rad/s^2",
    )
    pitch_rate_fraction: float = num(
        NONNEG,
        key="PRATE",
        hi=_HI_FRACTION,
        text="shifter speed share for pitch rate, 0 off",
        default=0.5,
        note="|theta_c_dot|, |q_c| <= f m_s s_dot / (m BG): 0.24, so 0.2",
    )
    yaw_accel_fraction: float = num(
        NONNEG,
        key="YACC",
        hi=_HI_FRACTION,
        text="rudder moment share to stop yaw, 0 off",
        default=0.3,
        note="heading stopped at f of the rudder's moment at speed u: 0.041 rad/s^2 at 1.1 m/s",
    )
    anti_windup_rate: bool = flag(
        key="AWRATE",
        slot="anti_windup_rate",
        text="freeze also while a servo is rate-limited (0/1)",
        default=True,
        note="freeze also while a servo runs at its rate limit",
    )


@dataclass(frozen=True)
class Allocation:
    """Allocation of the forces to the actuators (docs/paper_notes.md)."""

    speed_floor_m_s: float = num(
        POS,
        key="UFLOOR",
        slot="speed_floor",
        hi=_HI_SPEED,
        text="surge floor of the rudder authority",
        unit="m/s",
        default=0.5,
        note="rudder authority is computed with u >= this",
    )


# The switching part every baseline of Section 4.2 shares, declared once (field order, and so
# the parameter table, stays as each section lists it).
def _eps_s() -> Any:
    return num(
        NONNEG,
        key="EPS",
        slot="b_eps",
        hi=_HI_FORCE,
        text="switching gain eps_s on sign(S)",
        default=1.0,
    )


def _l_s() -> Any:
    return num(
        NONNEG, key="LS", slot="b_l_s", hi=_HI_FORCE, text="switching gain l_s on S", default=1.2
    )


def _boundary_layer() -> Any:
    return num(NONNEG, key="BLAYER", slot="b_boundary_layer", hi=_HI_WIDTH,
               text="boundary layer phi: sat(S/phi) for sign(S), 0 off", default=0.0,
               note="0: sign(S) as printed; phi > 0: sat(S / phi) (smoothing)")  # fmt: skip


@dataclass(frozen=True)
class Method1:
    """Non-singular fixed-time sliding surface (paper Section 4.2, ref. [26]; Table 2)."""

    l4: V6 = vec(
        6,
        POS,
        key="L4",
        slot="l_a",
        hi=_HI_GAIN,
        on="nu",
        text="surface gain l4 on int sig^(2 z1 - 1)(e)",
        default=(0.8, 0.8, 0.8, 1.0, 1.0, 1.0),
    )
    l5: V6 = vec(
        6,
        POS,
        key="L5",
        slot="l_b",
        hi=_HI_GAIN,
        on="nu",
        text="surface gain l5 on int sig^(2 z2 - 1)(e)",
        default=(1.2, 1.2, 1.2, 0.9, 0.9, 1.2),
    )
    l6: V6 = vec(
        6,
        POS,
        key="L6",
        slot="l_c",
        hi=_HI_GAIN,
        on="nu",
        text="surface gain l6 on int e",
        default=(0.6, 0.6, 0.6, 0.5, 0.5, 0.5),
    )
    z1: float = num(
        POS,
        key="Z1",
        hi=_HI_POWER,
        text="exponent z1 of sig^(2 z1 - 1)",
        default=0.6363636363636364,
        note="7/11",
    )
    z2: float = num(
        POS, key="Z2", hi=_HI_POWER, text="exponent z2 of sig^(2 z2 - 1)", default=1.8, note="9/5"
    )
    eps_s: float = _eps_s()
    l_s: float = _l_s()
    boundary_layer: float = _boundary_layer()
    scale_by_mass: bool = flag(
        key="MSCALE",
        slot="b_scale_by_mass",
        text="terms times M (0/1)",
        default=False,
        note="as printed: the gains act in N and N m",
    )


@dataclass(frozen=True)
class Method2:
    """Finite-time integral sliding mode (paper Section 4.2, ref. [13]; Table 2)."""

    l2: V6 = vec(
        6,
        POS,
        key="L2",
        slot="l_a",
        hi=_HI_GAIN,
        on="nu",
        text="surface gain l2 on sig^(gamma1)(x)",
        default=(1.0, 1.0, 1.0, 1.0, 1.0, 1.0),
    )
    l3: V6 = vec(
        6,
        POS,
        key="L3",
        slot="l_b",
        hi=_HI_GAIN,
        on="nu",
        text="surface gain l3 on sig^(q1)(e)",
        default=(1.2, 1.2, 1.0, 0.8, 1.2, 1.8),
    )
    gamma1: float = num(
        POS,
        key="GAMMA1",
        slot="b_k1",
        hi=_HI_POWER,
        text="exponent gamma1 of sig^(gamma1)(x)",
        default=3.8,
    )
    q1: float = num(
        POS, key="Q1", slot="b_k2", hi=_HI_POWER, text="exponent q1 of sig^(q1)(e)", default=1.7
    )
    eps_s: float = _eps_s()
    l_s: float = _l_s()
    boundary_layer: float = _boundary_layer()
    scale_by_mass: bool = flag(
        key="MSCALE",
        slot="b_scale_by_mass",
        text="switching terms times M (0/1)",
        default=False,
        note="as printed: the switching terms act in N and N m",
    )


@dataclass(frozen=True)
class Method3:
    """Robust integral sliding mode (paper Section 4.2, ref. [5]; Table 2)."""

    l1: V6 = vec(
        6,
        POS,
        key="L1",
        slot="l_a",
        hi=_HI_GAIN,
        on="nu",
        text="surface gain l1 on int e",
        default=(0.5, 0.5, 0.5, 1.0, 1.0, 1.0),
    )
    eps_s: float = _eps_s()
    l_s: float = _l_s()
    boundary_layer: float = _boundary_layer()
    scale_by_mass: bool = flag(
        key="MSCALE",
        slot="b_scale_by_mass",
        text="terms times M (0/1)",
        default=False,
        note="as printed: the gains act in N and N m",
    )


@dataclass(frozen=True)
class Remus:
    """A REMUS-class autopilot (docs/paper_notes.md, "A practitioner's baseline").

    Integral line-of-sight heading (Fossen 2021, ch. 12; Borhaug, Pavlov & Pettersen 2008), a
    depth -> pitch -> moving-mass cascade and a surge PI with drag feed-forward, each loop's
    gain in the unit of the acceleration it asks for (tau = M_ii times it). The ``*_int_max``
    bound what an integral term may contribute, in the unit of that term.
    """

    k_x: float = num(
        NONNEG,
        key="KX",
        slot="rm_k_x",
        hi=_HI_OUTER,
        text="along-track P on u_c",
        unit="1/s",
        default=0.05,
        note="along-track P: a 10 m lag asks 0.5 m/s more (the cap)",
    )
    k_ix: float = num(
        NONNEG,
        key="KIX",
        slot="rm_k_ix",
        hi=_HI_OUTER,
        text="along-track I on u_c",
        unit="1/s^2",
        default=0.0005,
        note="along-track I: removes a steady lag in minutes",
    )
    # |u_c - |p_d_dot|| from the along-track PI
    along_max_m_s: float = num(
        NONNEG,
        key="XCMAX",
        slot="rm_along_max",
        hi=_HI_SPEED,
        text="bound on the along-track PI",
        unit="m/s",
        default=0.5,
        note="as guidance.max_correction_m_s for the other methods",
    )
    along_int_max_m_s: float = num(
        NONNEG, key="XIMAX", hi=_HI_SPEED, text="bound on its I term", unit="m/s", default=0.2
    )
    k_u: float = num(
        POS,
        key="KU",
        slot="rm_k_u",
        hi=_HI_GAIN,
        text="surge P",
        unit="1/s",
        default=0.5,
        note="surge P: 2 s; 1 m/s short asks 50 N (thrust max 100 N)",
    )
    k_iu: float = num(
        NONNEG,
        key="KIU",
        slot="rm_k_iu",
        hi=_HI_GAIN,
        text="surge I",
        unit="1/s^2",
        default=0.05,
        note="surge I, over the drag feed-forward's model error",
    )
    surge_int_max_m_s2: float = num(
        NONNEG,
        key="UIMAX",
        hi=_HI_SMALL,
        text="bound on surge I",
        unit="m/s^2",
        default=0.3,
        note="30 N",
    )
    lookahead_m: float = num(
        POS,
        key="DELTA",
        slot="rm_lookahead",
        hi=_HI_WIDTH,
        text="ILOS look-ahead Delta",
        unit="m",
        default=6.0,
        note="ILOS Delta (5-8 m worked in the prototype)",
    )
    k_y: float = num(
        NONNEG,
        key="KY",
        slot="rm_k_y",
        hi=_HI_SMALL,
        text="ILOS integral gain kappa, 0 plain LOS",
        default=0.3,
        note="ILOS kappa: s^2 + (U/Delta) s + U kappa/Delta^2, zeta ~0.9",
    )
    # |kappa y_int|: the crab angle <= atan(this / Delta)
    cross_int_max_m: float = num(
        NONNEG,
        key="YIMAX",
        hi=_HI_WIDTH,
        text="bound on kappa y_int",
        unit="m",
        default=3.0,
        note="crab angle up to atan(3/6) = 27 deg",
    )
    # heading P [1/s^2]; r_c = k_psi / k_r ssa(psi_d - psi)
    k_psi: float = num(
        POS,
        key="KPSI",
        slot="rm_k_psi",
        hi=_HI_GAIN,
        text="heading P",
        unit="1/s^2",
        default=0.5,
        note="heading P: r_c = 0.5 ssa(psi_d - psi), 2 s (0.24: 2x the steady cross-track error "
        "under eq. 58)",
    )
    k_r: float = num(
        POS,
        key="KR",
        slot="rm_k_r",
        hi=_HI_GAIN,
        text="yaw-rate damping",
        unit="1/s",
        default=1.0,
        note="yaw-rate loop 1 s; 0.1 rad/s short asks 8.8 N m, about the rudder's 10 N m at 1 m/s",
    )
    k_ipsi: float = num(
        NONNEG,
        key="KIPSI",
        slot="rm_k_ipsi",
        hi=_HI_GAIN,
        text="heading I",
        unit="1/s^3",
        default=0.005,
        note="heading I: the rudder trim of a steady turn",
    )
    heading_int_max_rad_s2: float = num(
        NONNEG,
        key="PSIIMAX",
        hi=_HI_SMALL,
        text="bound on heading I",
        unit="rad/s^2",
        default=0.05,
        note="4.4 N m",
    )
    # depth P [1/m]: theta_d = theta_path + atan(k_z e_z + ...)
    k_z: float = num(
        NONNEG,
        key="KZ",
        slot="rm_k_z",
        hi=_HI_SMALL,
        text="depth P inside the atan",
        unit="1/m",
        default=0.15,
        note="depth P: 1 m too deep asks 8.5 deg nose up; 7 s at 1 m/s",
    )
    k_iz: float = num(
        NONNEG,
        key="KIZ",
        slot="rm_k_iz",
        hi=_HI_SMALL,
        text="depth I inside the atan",
        unit="1/(m s)",
        default=0.002,
        note="depth I: the angle of attack of a steady glide",
    )
    # |k_iz int e_z|, inside the atan
    depth_int_max: float = num(
        NONNEG,
        key="ZIMAX",
        hi=_HI_SMALL,
        text="bound on depth I (atan argument)",
        default=0.2,
        note="11 deg of pitch",
    )
    # pitch P [1/s^2]; q_c = k_theta / k_q (theta_d - theta)
    k_theta: float = num(
        POS,
        key="KTH",
        slot="rm_k_theta",
        hi=_HI_GAIN,
        text="pitch P",
        unit="1/s^2",
        default=1.0,
        note="pitch P: q_c = 0.67 (theta_d - theta); 0.25 left a 2.9 deg pitch swing at eq. 58's "
        "0.2 rad/s",
    )
    k_q: float = num(
        POS,
        key="KQ",
        slot="rm_k_q",
        hi=_HI_GAIN,
        text="pitch-rate damping",
        unit="1/s",
        default=1.5,
        note="pitch-rate loop; with W BG / M_qq = 0.16 s^-2 of restoring, omega_n 1.08 rad/s, "
        "zeta 0.7",
    )
    k_itheta: float = num(
        NONNEG,
        key="KITH",
        slot="rm_k_itheta",
        hi=_HI_GAIN,
        text="pitch I",
        unit="1/s^3",
        default=0.05,
        note="pitch I: the shifter's trim against the restoring moment",
    )
    pitch_int_max_rad_s2: float = num(
        NONNEG,
        key="THIMAX",
        hi=_HI_SMALL,
        text="bound on pitch I",
        unit="rad/s^2",
        default=0.1,
        note="9.1 N m (the shifter's whole moment is 14.5 N m)",
    )
    k_phi: float = num(
        NONNEG,
        key="KPHI",
        slot="rm_k_phi",
        hi=_HI_GAIN,
        text="roll P",
        unit="1/s^2",
        default=1.0,
        note="roll P: the roll masses' 3.4 N m at 0.24 rad",
    )
    k_p: float = num(
        NONNEG,
        key="KP",
        slot="rm_k_p",
        hi=_HI_GAIN,
        text="roll-rate damping",
        unit="1/s",
        default=1.0,
        note="roll-rate damping",
    )


@dataclass(frozen=True)
class Battery:
    """The low-battery failsafe (controller_service/failsafe.py): the remaining energy, as a
    share of the pack's, below which the vehicle returns to launch, and then surfaces."""

    low_fraction: float = num(
        POS,
        key="LOW_THR",
        hi=_HI_FRACTION,
        text="return to launch below this remaining share",
        default=0.2,
        note="20 %: at the 1.5 m/s cap the 400 Wh pack's last 20 % (48 min) brings it back "
        "from 4 km",
    )
    critical_fraction: float = num(
        POS,
        key="CRIT_THR",
        hi=_HI_FRACTION,
        text="surface below this remaining share",
        default=0.07,
        note="7 %, PX4's BAT_CRIT_THR: enough to climb to the surface and be recovered there",
    )


@dataclass(frozen=True)
class Gains:
    kinematic: Kinematic
    fontsm: Fontsm
    reaching: Reaching
    adaptive: Adaptive
    guidance: Guidance
    allocation: Allocation
    method1: Method1
    method2: Method2
    method3: Method3
    remus: Remus
    battery: Battery
    source: str = "<memory>"


SECTIONS: dict[str, type] = {
    "kinematic": Kinematic,
    "fontsm": Fontsm,
    "reaching": Reaching,
    "adaptive": Adaptive,
    "guidance": Guidance,
    "allocation": Allocation,
    "method1": Method1,
    "method2": Method2,
    "method3": Method3,
    "remus": Remus,
    "battery": Battery,
}


#: The source of the shipped gains, as their errors and run records name it.
SHIPPED = "shipped gains (controller_service/gains.py)"


@cache
def shipped_gains() -> Gains:
    """The shipped gains: every field's declared default. Frozen, so one copy serves all."""
    gains = Gains(**{name: cls() for name, cls in SECTIONS.items()}, source=SHIPPED)
    _cross_checks(gains, SHIPPED)
    return gains


def default_gains_path() -> Path:
    """``data/gains.toml``: the shipped gains written out, generated (a template to copy)."""
    return Path(__file__).resolve().parent / "data" / "gains.toml"


def gains_table(gains: Gains) -> dict[str, dict[str, Any]]:
    """``gains`` as the tables :func:`gains_from_dict` reads (vectors as lists)."""
    return {
        name: {
            f.name: list(v) if isinstance(v := getattr(getattr(gains, name), f.name), tuple) else v
            for f in fields(cls)
        }
        for name, cls in SECTIONS.items()
    }


def load_gains(path: str | Path | None = None) -> Gains:
    """The shipped gains (no ``path``), or a gains file read and validated.

    A file that starts with ``extends = "default"`` lists only what it changes from the
    shipped gains (see ``data/gains_fixed_time.toml``).
    """
    if path is None:
        return shipped_gains()
    path = Path(path)
    data = _read(path)
    base = data.pop("extends", None)
    if base is not None:
        if base != "default":
            raise GainsError(f'{path}: extends must be "default" (the shipped gains), got {base!r}')
        data = _merge(gains_table(shipped_gains()), data, str(path))
    return gains_from_dict(data, source=str(path))


def _read(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise GainsError(f"{path}: cannot read gains: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise GainsError(f"{path}: not valid TOML: {exc}") from exc


def _merge(base: dict[str, Any], over: dict[str, Any], src: str) -> dict[str, Any]:
    """``base`` with the tables of ``over`` laid on top key by key (an overlay file)."""
    out = {name: dict(table) for name, table in base.items()}
    for name, table in over.items():
        if name not in out or not isinstance(table, dict):
            raise GainsError(f"{src}: unknown table [{name}]")
        for key, value in table.items():
            if key not in out[name]:
                raise GainsError(f"{src}: unknown key {name}.{key}")
            out[name][key] = value
    return out


def gains_from_dict(data: dict[str, Any], *, source: str = "<memory>") -> Gains:
    for key in data:
        if key not in SECTIONS:
            raise GainsError(f"{source}: unknown table [{key}]")
    sections = {
        name: build_section(
            table_at(data, (name,), source, GainsError), name, cls, source, GainsError
        )
        for name, cls in SECTIONS.items()
    }
    gains = Gains(**sections, source=source)
    _cross_checks(gains, source)
    return gains


def _cross_checks(gains: Gains, source: str) -> None:
    """The checks between fields (a GainsError naming them, see :class:`GainsError`)."""
    f = gains.fontsm
    if not 0.0 < f.alpha < 1.0:
        raise _cross_check(source, f"{{0}} = {f.alpha} must be in (0, 1)", ("fontsm", "alpha"))
    b = gains.battery
    if b.critical_fraction >= b.low_fraction:
        raise _cross_check(
            source, "{0} must be below {1}", ("battery", "critical_fraction"),
            ("battery", "low_fraction"),
        )  # fmt: skip
    g = gains.guidance
    if g.u_min_m_s > g.u_max_m_s:
        raise _cross_check(
            source, "{0} must not exceed {1}", ("guidance", "u_min_m_s"), ("guidance", "u_max_m_s")
        )
    for key in ("pitch_hold_fraction", "pitch_accel_fraction", "pitch_rate_fraction",
                "yaw_accel_fraction"):  # fmt: skip
        if getattr(g, key) > 1.0:
            raise _cross_check(
                source, "{0} must not exceed 1 (a share of a limit)", ("guidance", key)
            )
    # Holding theta_c and stopping the pitch share the one moment of the shifter.
    if g.pitch_hold_fraction + g.pitch_accel_fraction > 1.0:
        raise _cross_check(
            source,
            "{0} + {1} must not exceed 1",
            ("guidance", "pitch_hold_fraction"),
            ("guidance", "pitch_accel_fraction"),
        )
