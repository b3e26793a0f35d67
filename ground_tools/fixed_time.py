"""Does the manifold converge in fixed time with a given gain set?  (``auv-ground fixed-time``)

On sigma = 0 the paper's Theorem 1 studies the error dynamics of eq. 33; in the integer-order
limit it works with (its eq. 36)

    e_dot = -x1 sig^(k1)(e) - x2 sig^(k2)(e),    k1 = m1/m2, k2 = p1/p2,

whose time to go from e0 to e1 is exactly T = Integral_{e1}^{e0} de / (x1 e^k1 + x2 e^k2).
Fixed-time convergence (Polyakov 2012, Lemma 1; the paper's Lemma 1) needs k1 < 1 < k2: then T
from any e0 to 0 is finite and bounded by T(infinity -> 0). With Table 1's k1 = 5/3 the
integrand grows like e^-k1 near 0 and T to 0 is infinite from every e0; the time to reach
1e-n grows without bound as n grows. The paper's bound eq. 39 is printed beside: its first term
has the factor 1 / (1 - (m1 + m2)/(2 m2)), negative when m1/m2 > 1.
"""

from __future__ import annotations

import math

import numpy as np

from controller_service.gains import Gains

_START = (0.01, 0.1, 1.0, 10.0, 100.0)
_TARGET = (1e-3, 1e-6, 1e-9, 0.0)


def travel_time(e0: float, e1: float, x1: float, x2: float, k1: float, k2: float) -> float:
    """Exact time for e_dot = -x1 e^k1 - x2 e^k2 to go from e0 down to e1 (inf if never)."""
    if e1 == 0.0:
        if k1 >= 1.0:
            return math.inf
        # Below e_s the k1 term dominates: integrate it in closed form there.
        e_s = min(e0, 1e-12)
        head = e_s ** (1.0 - k1) / (x1 * (1.0 - k1))
        return head + travel_time(e0, e_s, x1, x2, k1, k2) if e0 > e_s else head
    u = np.linspace(math.log(e1), math.log(e0), 20001)
    e = np.exp(u)
    integrand = e / (x1 * e**k1 + x2 * e**k2)
    return float(np.sum(0.5 * (integrand[1:] + integrand[:-1]) * np.diff(u)))


def paper_bound_eq39(x1: float, x2: float, m1: float, m2: float, p1: float, p2: float) -> float:
    """The paper's eq. 39 for t_smi with n = 6 (as printed), whatever its sign."""
    a = (m1 + m2) / (2 * m2)
    b = (p1 + p2) / (2 * p2)
    n = 6
    first = 1.0 / (x1 * 2**a * (1.0 - a))
    second = 1.0 / (x2 * 2**b * n ** ((p2 - p1) / (2 * p2)) * (b - 1.0))
    return first + second


def report(gains: Gains) -> str:
    f = gains.fontsm
    k1, k2 = f.m1 / f.m2, f.p1 / f.p2
    lines = [
        f"Manifold exponents m1/m2 = {k1:.4g}, p1/p2 = {k2:.4g} ({gains.source})",
        "fixed-time lemma needs m1/m2 < 1 < p1/p2: "
        + ("satisfied" if k1 < 1.0 < k2 else "NOT satisfied"),
        "",
    ]
    for dof, row in (("u", 0), ("r", 5)):
        x1, x2 = f.X1[row], f.X2[row]
        lines.append(f"DOF {dof} (x1 = {x1:g}, x2 = {x2:g}): time (s) from |e0| to |e1|")
        lines.append("  e0 \\ e1 " + "".join(f"{t:>12g}" for t in _TARGET))
        for e0 in _START:
            cells = "".join(
                f"{travel_time(e0, e1, x1, x2, k1, k2):12.4g}" for e1 in _TARGET if e1 < e0
            )
            lines.append(f"  {e0:<8g}{cells}")
        bound = paper_bound_eq39(x1, x2, f.m1, f.m2, f.p1, f.p2)
        lines.append(f"  paper's eq. 39 bound with these gains: {bound:.4g} s")
        lines.append("")
    return "\n".join(lines)
