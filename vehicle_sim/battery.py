"""The battery: the energy the vehicle draws, period by period (the vehicle file's [battery]).

Power drawn (W) over a period from the plant state at its start and end (a pure function;
the node keeps the running total):

* propeller: actuator-disk momentum theory. Thrust T through a disk of area A = pi D^2 / 4 in
  water of density rho, with inflow u_a = max(0, u sign T) (the surge speed along the thrust),
  induces v_i = (sqrt(u_a^2 + 2 |T| / (rho A)) - u_a) / 2, and the ideal shaft power is
  |T| (u_a + v_i): T u at speed, |T|^1.5 / sqrt(2 rho A) at the bollard. Electrical power is
  that over ``propulsive_efficiency``.
* moving masses and rudder: the work of their drives over ``actuator_efficiency``. The pitch
  shifter's drive holds its mass against gravity, m g |dx|; the roll masses', n m e g |dphi|;
  the rudder's, its hinge moment |Y_uudelta| u^2 |delta| ``rudder_hinge_arm_m`` times |ddelta|.
* hotel load: ``hotel_load_W``, always.

The pack: ``cells`` in series, each's open-circuit voltage linear in the state of charge from
``cell_empty_V`` to ``cell_full_V``; current I = P / V_oc, terminal voltage V_oc - R I. The
simulator sends BATTERY_STATUS every :data:`REPORT_PERIOD_S` of simulated time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from auv_core.kinematics import FloatArray
from auv_core.link.codec import BatterySample
from auv_core.vehicle import VehicleParams
from vehicle_sim import plant

REPORT_PERIOD_S = 1.0  # BATTERY_STATUS on the vehicle link: once per simulated second


@dataclass(frozen=True)
class BatteryState:
    """What the pack has given since the run began: energy (J) and charge (C)."""

    energy_J: float = 0.0
    charge_C: float = 0.0


def propeller_power_W(thrust_N: float, u_m_s: float, p: VehicleParams) -> float:
    """Electrical power the propeller draws for ``thrust_N`` at surge ``u_m_s`` (docstring)."""
    b = p.battery
    t = abs(thrust_N)
    if t == 0.0:
        return 0.0
    area = math.pi * b.propeller_diameter_m**2 / 4.0
    u_a = max(0.0, math.copysign(u_m_s, thrust_N))
    v_i = 0.5 * (math.sqrt(u_a * u_a + 2.0 * t / (p.water.density_kg_m3 * area)) - u_a)
    return t * (u_a + v_i) / b.propulsive_efficiency


def actuator_energy_J(a0: FloatArray, a1: FloatArray, u_m_s: float, p: VehicleParams) -> float:
    """Energy the drives take to move the actuators from ``a0`` to ``a1`` (4,): thrust (N,
    not a drive), rudder (rad), shifter (m), roll masses (rad)."""
    g = p.rigid_body.gravity_m_s2
    s, r, b = p.pitch_shifter, p.roll_masses, p.battery
    delta = 0.5 * abs(a0[1] + a1[1])
    hinge = abs(p.rudder.Y_uudelta) * u_m_s * u_m_s * delta * b.rudder_hinge_arm_m
    work = (s.mass_kg * g * abs(a1[2] - a0[2]) + r.count * r.mass_kg * r.eccentricity_m * g
            * abs(a1[3] - a0[3]) + hinge * abs(a1[1] - a0[1]))  # fmt: skip
    return work / b.actuator_efficiency


def period_energy_J(
    before: plant.PlantState, after: plant.PlantState, dt: float, p: VehicleParams
) -> float:
    """Energy drawn over one period of ``dt`` (s) from state ``before`` to state ``after``
    (trapezoid in the thrust's power, the actuators' moves, the hotel load)."""
    u0, u1 = float(before.nu[0]), float(after.nu[0])
    prop = 0.5 * (propeller_power_W(before.thrust_N, u0, p)
                  + propeller_power_W(after.thrust_N, u1, p))  # fmt: skip
    moves = actuator_energy_J(before.actuators, after.actuators, 0.5 * (u0 + u1), p)
    return (prop + p.battery.hotel_load_W) * dt + moves


def capacity_J(p: VehicleParams) -> float:
    return p.battery.capacity_Wh * 3600.0


def open_circuit_V(state: BatteryState, p: VehicleParams) -> float:
    """The pack's open-circuit voltage at its state of charge (linear per cell)."""
    b = p.battery
    soc = max(0.0, 1.0 - state.energy_J / capacity_J(p))
    return b.cells * (b.cell_empty_V + (b.cell_full_V - b.cell_empty_V) * soc)


def drain(state: BatteryState, energy_J: float, dt: float, p: VehicleParams) -> BatteryState:
    """The pack after giving ``energy_J`` over ``dt`` (s)."""
    current = energy_J / dt / open_circuit_V(state, p) if dt > 0 else 0.0
    return BatteryState(state.energy_J + energy_J, state.charge_C + current * dt)


def sample(state: BatteryState, power_W: float, p: VehicleParams) -> BatterySample:
    """The pack as its monitor reports it while ``power_W`` is drawn."""
    v_oc = open_circuit_V(state, p)
    current = power_W / v_oc
    remaining = max(0.0, 1.0 - state.energy_J / capacity_J(p))
    return BatterySample(voltage_V=v_oc - p.battery.internal_resistance_ohm * current,
                         current_A=current, consumed_C=state.charge_C,
                         consumed_J=state.energy_J, remaining=remaining,
                         cells=int(p.battery.cells))  # fmt: skip
