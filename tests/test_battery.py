"""The simulated battery and depth sensor, and the low-battery failsafe (issue 15, 5).

Model truths first (closed forms of vehicle_sim/battery.py and depth_sensor.py), then a short
lockstep flight of the paper's Scenario 2 with a pack of a third of a watt-hour (a vehicle-file
overlay): the simulator's BATTERY_STATUS drains, the controller relays it with its charge
state, and the failsafe trips once at BAT_LOW_THR and once at BAT_CRIT_THR, never again.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import PairSpec, StartPairs, scale
from pymavlink.dialects.v20 import common as mavlink

from auv_core import kernels
from auv_core import link as _link  # noqa: F401  (MAVLink 2 before pymavlink loads)
from auv_core.link.codec import decode_battery, encode_battery
from auv_core.vehicle import default_params_path, load_vehicle_params
from controller_service.failsafe import BatteryFailsafe, ReturnToLaunch, Surface
from controller_service.gains import shipped_gains
from vehicle_sim import battery, depth_sensor, plant

P = load_vehicle_params()


def _state(
    thrust: float = 0.0, u: float = 0.0, act: tuple[float, ...] = (0.0,) * 3
) -> plant.PlantState:
    """At rest but for surge ``u``, with thrust and (rudder, shifter, roll masses) ``act``."""
    s = plant.initial_state(nu=(u, 0, 0, 0, 0, 0))
    x = np.array(s.x)
    x[kernels.ACTUATORS] = (thrust, *act)
    return dataclasses.replace(s, x=x)


def test_state_layout_the_tests_assume() -> None:
    s = _state(10.0, 1.0, (0.1, 0.05, 0.2))
    assert (s.thrust_N, s.rudder_rad, s.shifter_m, s.roll_mass_rad) == (10.0, 0.1, 0.05, 0.2)
    assert s.nu[0] == 1.0


def test_propeller_power_closed_forms() -> None:
    b, rho = P.battery, P.water.density_kg_m3
    area = math.pi * b.propeller_diameter_m**2 / 4.0
    # At the bollard, momentum theory's ideal power T^1.5 / sqrt(2 rho A).
    bollard = 100.0**1.5 / math.sqrt(2.0 * rho * area) / b.propulsive_efficiency
    assert battery.propeller_power_W(100.0, 0.0, P) == pytest.approx(bollard, rel=1e-12)
    assert battery.propeller_power_W(-100.0, 0.0, P) == pytest.approx(bollard, rel=1e-12)
    # Fast and lightly loaded, it tends to T u (the induced velocity vanishes).
    fast = battery.propeller_power_W(1.0, 20.0, P)
    assert fast == pytest.approx(1.0 * 20.0 / b.propulsive_efficiency, rel=1e-3)
    assert battery.propeller_power_W(0.0, 1.5, P) == 0.0


def test_energy_of_a_period_hotel_and_moving_masses() -> None:
    b, g = P.battery, P.rigid_body.gravity_m_s2
    rest = _state()
    assert battery.period_energy_J(rest, rest, 10.0, P) == pytest.approx(b.hotel_load_W * 10.0)
    moved = _state(act=(0.0, 0.1, 0.0))  # the pitch shifter 0.1 m along its stroke
    shifter = P.pitch_shifter.mass_kg * g * 0.1 / b.actuator_efficiency
    assert battery.period_energy_J(rest, moved, 0.01, P) == pytest.approx(
        b.hotel_load_W * 0.01 + shifter
    )
    r = P.roll_masses
    rolled = _state(act=(0.0, 0.0, 0.2))
    swing = r.count * r.mass_kg * r.eccentricity_m * g * 0.2 / b.actuator_efficiency
    energy = battery.actuator_energy_J(rest.actuators, rolled.actuators, 0.0, P)
    assert energy == pytest.approx(swing)


def test_pack_voltage_charge_and_the_wire_round_trip() -> None:
    b = P.battery
    full = battery.BatteryState()
    assert battery.open_circuit_V(full, P) == pytest.approx(b.cells * b.cell_full_V)
    half_j = battery.capacity_J(P) / 2.0
    half = battery.drain(full, half_j, 3600.0, P)
    mid_V = b.cells * (b.cell_full_V + b.cell_empty_V) / 2.0
    assert battery.open_circuit_V(half, P) == pytest.approx(mid_V)
    assert half.charge_C == pytest.approx(half_j / (b.cells * b.cell_full_V))
    s = battery.sample(half, 100.0, P)
    assert s.remaining == pytest.approx(0.5) and s.current_A > 0.0
    sag = b.internal_resistance_ohm * s.current_A
    assert s.voltage_V == pytest.approx(battery.open_circuit_V(half, P) - sag)
    (msg,) = mavlink.MAVLink(None).parse_buffer(encode_battery(s).pack(mavlink.MAVLink(None)))
    back = decode_battery(msg)
    assert back.voltage_V == pytest.approx(s.voltage_V, abs=b.cells * 1e-3)
    assert back.current_A == pytest.approx(s.current_A, abs=0.01)
    assert back.remaining == 0.5 and back.cells == b.cells


def test_depth_sensor_hydrostatics_quantisation_and_seed() -> None:
    quiet = dataclasses.replace(
        P, depth_sensor=dataclasses.replace(P.depth_sensor, noise_std_Pa=0.0)
    )
    w, res = P.water, P.depth_sensor.resolution_Pa
    truth = w.surface_pressure_Pa + w.density_kg_m3 * P.rigid_body.gravity_m_s2 * 10.0
    assert depth_sensor.pressure_Pa(10.0, P) == pytest.approx(truth)
    r = depth_sensor.reading(5, 10.0, quiet, np.random.default_rng(0))
    assert r.press_abs_Pa == round(truth / res) * res and r.t_ms == 5
    assert depth_sensor.depth_of(r.press_abs_Pa, P) == pytest.approx(10.0, abs=res / 9000.0)
    a = [depth_sensor.reading(0, 3.0, P, np.random.default_rng(7)).press_abs_Pa for _ in range(2)]
    assert a[0] == a[1]  # the same seed, the same reading
    rng = np.random.default_rng(1)
    many = [depth_sensor.reading(0, 3.0, P, rng).press_abs_Pa for _ in range(400)]
    assert np.std(many) == pytest.approx(P.depth_sensor.noise_std_Pa, rel=0.25)


def test_the_failsafe_trips_once_per_level_and_latches() -> None:
    fs = BatteryFailsafe()
    judge = [fs.judge(r, low=0.2, critical=0.1) for r in (0.5, 0.19, 0.18, 0.21, 0.15, 0.09, 0.05)]
    actions = [a for _, due in judge for a in due]
    assert actions == [ReturnToLaunch("battery low: 19 %"), Surface("battery critical: 9 %")]
    assert [state for state, _ in judge] == [1, 2, 2, 1, 2, 3, 3]  # OK, LOW, CRITICAL
    fs.reset()
    assert fs.judge(0.05, low=0.2, critical=0.1)[1] == [Surface("battery critical: 5 %")]


def test_the_shipped_pack_lasts_the_papers_runs_at_full_power() -> None:
    """200 s at the propeller's full thrust at 3 m/s, every actuator at its top rate and the
    hotel load never reaches BAT_LOW_THR: the paper's scenarios cannot trip the failsafe."""
    g = P.rigid_body.gravity_m_s2
    s, r, rud, b = P.pitch_shifter, P.roll_masses, P.rudder, P.battery
    hinge = abs(rud.Y_uudelta) * 9.0 * rud.angle_max_rad * b.rudder_hinge_arm_m
    shifter = s.mass_kg * g * s.rate_max_m_s
    rolls = r.count * r.mass_kg * r.eccentricity_m * g * r.rate_max_rad_s
    actuators = (shifter + rolls + hinge * rud.rate_max_rad_s) / b.actuator_efficiency
    prop = battery.propeller_power_W(P.propeller.thrust_forward_max_N, 3.0, P)
    worst_W = prop + actuators + b.hotel_load_W
    used = worst_W * 200.0 / battery.capacity_J(P)
    assert 1.0 - used > shipped_gains().battery.low_fraction


def _small_pack(tmp: Path, capacity_wh: float) -> Path:
    text = default_params_path().read_text(encoding="utf-8")
    assert "capacity_Wh = 400.0" in text
    path = tmp / "small_pack.toml"
    path.write_text(text.replace("capacity_Wh = 400.0", f"capacity_Wh = {capacity_wh}"))
    return path


def test_a_small_pack_trips_the_failsafe_once_per_level(
    lockstep_pairs: StartPairs, tmp_path: Path
) -> None:
    stats = tmp_path / "stats.json"
    (pair,) = lockstep_pairs([PairSpec(
        tmp_path / "run",
        sim_args=("--scenario", "2", "--duration", "20", "--vehicle",
                  str(_small_pack(tmp_path, 0.25)), "--stats-json", str(stats)),
        ctl_args=("--scenario", "2", "--autostart"),
    )])  # fmt: skip
    s = pair.session
    seen: list[tuple[int, int]] = []  # (battery_remaining %, charge_state) as the ground sees

    def keep(msgs: list[Any]) -> None:
        for msg in msgs:
            if msg.get_type() == "BATTERY_STATUS":
                assert (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 1)
                seen.append((msg.battery_remaining, msg.charge_state))

    deadline = time.monotonic() + scale(120.0)
    while pair.sim is not None and pair.sim.returncode is None and time.monotonic() < deadline:
        keep(s.poll(0.1))
    # The controller keeps relaying the last reading after the run: the drained pack.
    s.latest.pop("BATTERY_STATUS", None)
    s.wait_for({"BATTERY_STATUS"}, scale(30.0))
    keep([s.latest["BATTERY_STATUS"]])
    pair.stop()
    texts = s.texts
    low = [t for t in texts if t.startswith("battery low:")]
    crit = [t for t in texts if t.startswith("battery critical:")]
    assert len(low) == 1 and len(crit) == 1, texts  # said once each, never re-triggered
    assert texts.index(low[0]) < texts.index(crit[0])
    pct = int(low[0].split(":")[1].split("%")[0])
    assert 7 <= pct < 20  # the first report below BAT_LOW_THR (20 %), before BAT_CRIT_THR (7 %)
    # The autopilot returns at the low level and surfaces at the critical one.
    assert "returning to launch" in low[0] and "refused" not in low[0], low
    assert "surfacing" in crit[0] and "refused" not in crit[0], crit
    # Every relayed report carries the charge state its level asks (ground rates are of wall
    # time, so a short LOW spell of a fast lockstep run may fall between two of them).
    ok, low_, crit_ = (mavlink.MAV_BATTERY_CHARGE_STATE_OK, mavlink.MAV_BATTERY_CHARGE_STATE_LOW,
                       mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL)  # fmt: skip
    assert all(state == (crit_ if pct < 7 else low_ if pct < 20 else ok) for pct, state in seen)
    assert seen[0][1] == ok and seen[-1][1] == crit_, seen
    remaining = [pct for pct, _ in seen]
    assert remaining == sorted(remaining, reverse=True) and remaining[-1] < 7
    figures = json.loads(stats.read_text())
    # The propeller and the actuators drew beyond the hotel load.
    assert figures["battery_energy_J"] > 1.5 * P.battery.hotel_load_W * figures["simulated_s"]
