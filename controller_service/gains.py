"""The controller's typed configuration: gains (Table 1 and 2 of the paper) and guidance limits.

Loaded once at the edge from a TOML file (default ``controller_service/data/gains.toml``);
every key is required and checked. Vectors are per DOF.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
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
    """Outer loop, eq. 26-28."""

    kappa_eta: V6 = vec(
        6, POS, key="KETA", hi=_HI_OUTER, on="eta", text="outer gain kappa_eta, eq. 26-28 [1/s]"
    )
    kappa_s: V6 = vec(
        6, POS, key="KS", hi=_HI_OUTER, on="eta", text="outer sliding gain kappa_s, eq. 28 [1/s]"
    )
    rho_s: V6 = vec(
        6, NONNEG, key="RHO", hi=_HI_OUTER, on="eta", text="outer robust gain rho_s, eq. 28"
    )
    omega_s: V6 = vec(
        6, POS, key="OMG", hi=_HI_WIDTH, on="eta", text="outer tanh width Omega_s, eq. 28"
    )


@dataclass(frozen=True)
class Fontsm:
    """FoNTSM manifold, eq. 31."""

    alpha: float = num(
        POS,
        key="ALPHA",
        hi=1.0,
        hi_open=True,
        rebuild=True,
        text="fractional order alpha, eq. 31 (rebuilds)",
    )
    m1: float = num(POS, key="M1", hi=_HI_EXPONENT, text="exponent m1 of sig^(m1/m2), eq. 31")
    m2: float = num(POS, key="M2", hi=_HI_EXPONENT, text="exponent m2 of sig^(m1/m2), eq. 31")
    p1: float = num(POS, key="P1", hi=_HI_EXPONENT, text="exponent p1 of sig^(p1/p2), eq. 31")
    p2: float = num(POS, key="P2", hi=_HI_EXPONENT, text="exponent p2 of sig^(p1/p2), eq. 31")
    X1: V6 = vec(6, POS, key="X1", hi=_HI_GAIN, on="nu", text="manifold gain X1, eq. 31")
    X2: V6 = vec(6, POS, key="X2", hi=_HI_GAIN, on="nu", text="manifold gain X2, eq. 31")


@dataclass(frozen=True)
class Reaching:
    """Reaching law eq. 40 and the switching control eq. 42."""

    z1: float = num(POS, key="Z1", hi=_HI_EXPONENT, text="exponent z1 of sig^(z1/z2), eq. 40")
    z2: float = num(POS, key="Z2", hi=_HI_EXPONENT, text="exponent z2 of sig^(z1/z2), eq. 40")
    h1: float = num(POS, key="H1", hi=_HI_EXPONENT, text="exponent h1 of sig^(h1/h2), eq. 40")
    h2: float = num(POS, key="H2", hi=_HI_EXPONENT, text="exponent h2 of sig^(h1/h2), eq. 40")
    X3: V6 = vec(6, POS, key="X3", hi=_HI_GAIN, on="nu", text="reaching gain X3, eq. 40")
    X4: V6 = vec(6, POS, key="X4", hi=_HI_GAIN, on="nu", text="reaching gain X4, eq. 40")
    delta_s: float = num(
        POS, key="DELTA", hi=_HI_SMALL, text="unit-vector regularizer delta_s, eq. 42"
    )


@dataclass(frozen=True)
class Adaptive:
    """Fractional adaptive law eq. 43 and the dead zone of Remark 10."""

    phi: V3 = vec(3, NONNEG, key="PHI", hi=_HI_SMALL, text="adaptation rate phi_k, eq. 43")
    lam0: V3 = vec(3, NONNEG, key="LAM0", hi=_HI_FORCE, text="initial estimate lam_k(0), eq. 43")
    dead_zone: float = num(
        NONNEG, key="DZONE", hi=_HI_WIDTH, text="dead zone on |sigma|, Remark 10"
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
    )
    position_gain_scale: float = num(
        POS, key="PSCALE", hi=_HI_SMALL, text="scale of the outer gains on x, y, z"
    )
    max_correction_m_s: float = num(
        POS, key="MAXCORR", hi=_HI_SPEED, text="bound on |v_c - p_d_dot| [m/s]"
    )
    u_min_m_s: float = num(
        NONNEG, key="UMIN", hi=_HI_SPEED, text="lowest commanded surge u_c [m/s]"
    )
    u_max_m_s: float = num(POS, key="UMAX", hi=_HI_SPEED, text="highest commanded surge u_c [m/s]")
    rate_max_rad_s: float = num(
        POS, key="RATEMAX", hi=_HI_RATE, text="bound on commanded p, q, r [rad/s]"
    )
    theta_max_rad: float = num(
        POS, key="THETAMAX", hi=_HI_PITCH, text="bound on commanded pitch [rad]"
    )
    integral_limit: V6 = vec(
        6, POS, key="ILIM", hi=_HI_CLAMP, on="eta", text="clamp on the integral of eta_tilde"
    )
    nu_c_dot_filter_s: float = num(
        POS, key="NUCD_TAU", hi=_HI_TIME, text="nu_c derivative filter time constant [s]"
    )
    anti_windup: bool = flag(key="ANTIWINDUP", text="freeze integrals of saturated rows (0/1)")
    # The actuators' authority (docs/paper_notes.md, section 8); a fraction of 0 turns its
    # shaping off (the loop of section 3).
    pitch_hold_fraction: float = num(
        NONNEG, key="PHOLD", hi=_HI_FRACTION, text="shifter moment share for steady theta_c, 0 off"
    )
    pitch_accel_fraction: float = num(
        NONNEG, key="PACC", hi=_HI_FRACTION, text="shifter moment share to stop pitch, 0 off"
    )
    pitch_rate_fraction: float = num(
        NONNEG, key="PRATE", hi=_HI_FRACTION, text="shifter speed share for pitch rate, 0 off"
    )
    yaw_accel_fraction: float = num(
        NONNEG, key="YACC", hi=_HI_FRACTION, text="rudder moment share to stop yaw, 0 off"
    )
    anti_windup_rate: bool = flag(
        key="AWRATE", text="freeze also while a servo is rate-limited (0/1)"
    )


@dataclass(frozen=True)
class Allocation:
    speed_floor_m_s: float = num(
        POS, key="UFLOOR", hi=_HI_SPEED, text="surge floor of the rudder authority [m/s]"
    )


# The switching part every baseline of Section 4.2 shares, declared once (field order, and so
# the parameter table, stays as each section lists it).
def _eps_s() -> Any:
    return num(NONNEG, key="EPS", hi=_HI_FORCE, text="switching gain eps_s on sign(S)")


def _l_s() -> Any:
    return num(NONNEG, key="LS", hi=_HI_FORCE, text="switching gain l_s on S")


def _boundary_layer() -> Any:
    return num(NONNEG, key="BLAYER", hi=_HI_WIDTH,
               text="boundary layer phi: sat(S/phi) for sign(S), 0 off")  # fmt: skip


@dataclass(frozen=True)
class Method1:
    """Non-singular fixed-time sliding surface (paper Section 4.2, ref. [26])."""

    l4: V6 = vec(
        6, POS, key="L4", hi=_HI_GAIN, on="nu", text="surface gain l4 on int sig^(2 z1 - 1)(e)"
    )
    l5: V6 = vec(
        6, POS, key="L5", hi=_HI_GAIN, on="nu", text="surface gain l5 on int sig^(2 z2 - 1)(e)"
    )
    l6: V6 = vec(6, POS, key="L6", hi=_HI_GAIN, on="nu", text="surface gain l6 on int e")
    z1: float = num(POS, key="Z1", hi=_HI_POWER, text="exponent z1 of sig^(2 z1 - 1)")
    z2: float = num(POS, key="Z2", hi=_HI_POWER, text="exponent z2 of sig^(2 z2 - 1)")
    eps_s: float = _eps_s()
    l_s: float = _l_s()
    boundary_layer: float = _boundary_layer()
    scale_by_mass: bool = flag(key="MSCALE", text="terms times M (0/1)")


@dataclass(frozen=True)
class Method2:
    """Finite-time integral sliding mode (paper Section 4.2, ref. [13])."""

    l2: V6 = vec(6, POS, key="L2", hi=_HI_GAIN, on="nu", text="surface gain l2 on sig^(gamma1)(x)")
    l3: V6 = vec(6, POS, key="L3", hi=_HI_GAIN, on="nu", text="surface gain l3 on sig^(q1)(e)")
    gamma1: float = num(POS, key="GAMMA1", hi=_HI_POWER, text="exponent gamma1 of sig^(gamma1)(x)")
    q1: float = num(POS, key="Q1", hi=_HI_POWER, text="exponent q1 of sig^(q1)(e)")
    eps_s: float = _eps_s()
    l_s: float = _l_s()
    boundary_layer: float = _boundary_layer()
    scale_by_mass: bool = flag(key="MSCALE", text="switching terms times M (0/1)")


@dataclass(frozen=True)
class Method3:
    """Robust integral sliding mode (paper Section 4.2, ref. [5])."""

    l1: V6 = vec(6, POS, key="L1", hi=_HI_GAIN, on="nu", text="surface gain l1 on int e")
    eps_s: float = _eps_s()
    l_s: float = _l_s()
    boundary_layer: float = _boundary_layer()
    scale_by_mass: bool = flag(key="MSCALE", text="terms times M (0/1)")


@dataclass(frozen=True)
class Remus:
    """A REMUS-class autopilot (docs/paper_notes.md, "A practitioner's baseline").

    Integral line-of-sight heading (Fossen 2021, ch. 12; Borhaug, Pavlov & Pettersen 2008), a
    depth -> pitch -> moving-mass cascade and a surge PI with drag feed-forward, each loop's
    gain in the unit of the acceleration it asks for (tau = M_ii times it). The ``*_int_max``
    bound what an integral term may contribute, in the unit of that term.
    """

    k_x: float = num(NONNEG, key="KX", hi=_HI_OUTER, text="along-track P on u_c [1/s]")
    k_ix: float = num(NONNEG, key="KIX", hi=_HI_OUTER, text="along-track I on u_c [1/s^2]")
    # |u_c - |p_d_dot|| from the along-track PI
    along_max_m_s: float = num(
        NONNEG, key="XCMAX", hi=_HI_SPEED, text="bound on the along-track PI [m/s]"
    )
    along_int_max_m_s: float = num(
        NONNEG, key="XIMAX", hi=_HI_SPEED, text="bound on its I term [m/s]"
    )
    k_u: float = num(POS, key="KU", hi=_HI_GAIN, text="surge P [1/s]")
    k_iu: float = num(NONNEG, key="KIU", hi=_HI_GAIN, text="surge I [1/s^2]")
    surge_int_max_m_s2: float = num(
        NONNEG, key="UIMAX", hi=_HI_SMALL, text="bound on surge I [m/s^2]"
    )
    lookahead_m: float = num(POS, key="DELTA", hi=_HI_WIDTH, text="ILOS look-ahead Delta [m]")
    k_y: float = num(NONNEG, key="KY", hi=_HI_SMALL, text="ILOS integral gain kappa, 0 plain LOS")
    # |kappa y_int|: the crab angle <= atan(this / Delta)
    cross_int_max_m: float = num(NONNEG, key="YIMAX", hi=_HI_WIDTH, text="bound on kappa y_int [m]")
    # heading P [1/s^2]; r_c = k_psi / k_r ssa(psi_d - psi)
    k_psi: float = num(POS, key="KPSI", hi=_HI_GAIN, text="heading P [1/s^2]")
    k_r: float = num(POS, key="KR", hi=_HI_GAIN, text="yaw-rate damping [1/s]")
    k_ipsi: float = num(NONNEG, key="KIPSI", hi=_HI_GAIN, text="heading I [1/s^3]")
    heading_int_max_rad_s2: float = num(
        NONNEG, key="PSIIMAX", hi=_HI_SMALL, text="bound on heading I [rad/s^2]"
    )
    # depth P [1/m]: theta_d = theta_path + atan(k_z e_z + ...)
    k_z: float = num(NONNEG, key="KZ", hi=_HI_SMALL, text="depth P inside the atan [1/m]")
    k_iz: float = num(NONNEG, key="KIZ", hi=_HI_SMALL, text="depth I inside the atan [1/(m s)]")
    # |k_iz int e_z|, inside the atan
    depth_int_max: float = num(
        NONNEG, key="ZIMAX", hi=_HI_SMALL, text="bound on depth I (atan argument)"
    )
    # pitch P [1/s^2]; q_c = k_theta / k_q (theta_d - theta)
    k_theta: float = num(POS, key="KTH", hi=_HI_GAIN, text="pitch P [1/s^2]")
    k_q: float = num(POS, key="KQ", hi=_HI_GAIN, text="pitch-rate damping [1/s]")
    k_itheta: float = num(NONNEG, key="KITH", hi=_HI_GAIN, text="pitch I [1/s^3]")
    pitch_int_max_rad_s2: float = num(
        NONNEG, key="THIMAX", hi=_HI_SMALL, text="bound on pitch I [rad/s^2]"
    )
    k_phi: float = num(NONNEG, key="KPHI", hi=_HI_GAIN, text="roll P [1/s^2]")
    k_p: float = num(NONNEG, key="KP", hi=_HI_GAIN, text="roll-rate damping [1/s]")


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
    source: str = "<memory>"


_SECTIONS: dict[str, type] = {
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
}


def default_gains_path() -> Path:
    return Path(__file__).resolve().parent / "data" / "gains.toml"


def load_gains(path: str | Path | None = None) -> Gains:
    """Read and validate a gains file (default: the paper's Table 1 and 2).

    A file that starts with ``extends = "default"`` lists only what it changes from the
    shipped gains (see ``data/gains_fixed_time.toml``).
    """
    path = Path(path) if path is not None else default_gains_path()
    data = _read(path)
    base = data.pop("extends", None)
    if base is not None:
        if base != "default":
            raise GainsError(f'{path}: extends must be "default" (the shipped gains), got {base!r}')
        data = _merge(_read(default_gains_path()), data, str(path))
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
        if key not in _SECTIONS:
            raise GainsError(f"{source}: unknown table [{key}]")
    sections = {
        name: build_section(
            table_at(data, (name,), source, GainsError), name, cls, source, GainsError
        )
        for name, cls in _SECTIONS.items()
    }
    gains = Gains(**sections, source=source)
    f = gains.fontsm
    if not 0.0 < f.alpha < 1.0:
        raise _cross_check(source, f"{{0}} = {f.alpha} must be in (0, 1)", ("fontsm", "alpha"))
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
    return gains
