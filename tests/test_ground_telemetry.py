"""The telemetry a submarine's ground station shows, over the real ground link (issue 15, 5).

One controller + lockstep simulator pair for the module: the vehicle disarmed 5 m down with a
continuous yaw of 6.45 rad (the issue's "887 deg"), so that the controller paces it at wall
clock speed and every test reads the same still vehicle. Each test reproduces a finding of the
issue: unwrapped yaw, streams that never arrived (ATTITUDE_QUATERNION, EXTENDED_SYS_STATE,
VFR_HUD, ALTITUDE, SCALED_PRESSURE, BATTERY_STATUS), SYS_STATUS at 0 V and -1 %, and health that
says not armable and no global position; the last one reads it through the real mavsdk package.
"""

from __future__ import annotations

import asyncio
import math
import time
from pathlib import Path
from typing import Any

import pytest
from conftest import Pair, PairSpec, StartPairs, scale
from pymavlink.dialects.v20 import common as mavlink

from auv_core import link as _link  # noqa: F401  (MAVLink 2 before pymavlink loads)
from auv_core.link.commands import ARM_DISARM
from auv_core.link.endpoint import Endpoint, parse_address
from auv_core.link.mission_client import upload
from auv_core.mission.items import MissionItem
from auv_core.vehicle import load_vehicle_params

DEPTH, YAW = 5.0, 6.45
#: What the ground must now be sent, by message id.
NEW_STREAMS = {29: "SCALED_PRESSURE", 31: "ATTITUDE_QUATERNION", 74: "VFR_HUD", 141: "ALTITUDE",
               147: "BATTERY_STATUS", 245: "EXTENDED_SYS_STATE"}  # fmt: skip
MISSION = [
    MissionItem(0, 1, 16, 1, 1, 0.0, 1.0, 0.0, math.nan, 0, 0, 2.0),
    MissionItem(1, 1, 16, 0, 1, 0.0, 1.0, 0.0, math.nan, 300_000, 0, 2.0),
]  # local NED: home, then 30 m north, 2 m down
S = mavlink  # the sensor bits' names


@pytest.fixture(scope="module")
def pair(lockstep_pairs: StartPairs, tmp_path_factory: pytest.TempPathFactory) -> Pair:
    spec = PairSpec(
        tmp_path_factory.mktemp("telemetry"),
        sim_args=("--duration", "3600", "--initial-state", f"0,0,{DEPTH},0.05,0.1,{YAW}"),
    )
    (p,) = lockstep_pairs([spec])
    return p


def _latest(pair: Pair, *kinds: str, fresh: bool = True) -> dict[str, Any]:
    """The next message of each of ``kinds`` (sent after this call when ``fresh``)."""
    s = pair.session
    if fresh:
        for k in kinds:
            s.latest.pop(k, None)
    s.wait_for(set(kinds), scale(30.0))
    return {k: s.latest[k] for k in kinds}


def test_attitude_on_the_ground_is_wrapped_and_has_a_quaternion(pair: Pair) -> None:
    m = _latest(pair, "ATTITUDE", "ATTITUDE_QUATERNION", "GLOBAL_POSITION_INT")
    att, q, gpi = m["ATTITUDE"], m["ATTITUDE_QUATERNION"], m["GLOBAL_POSITION_INT"]
    for angle in (att.roll, att.pitch, att.yaw):
        assert -math.pi < angle <= math.pi
    assert att.yaw == pytest.approx(YAW - 2.0 * math.pi, abs=0.01)  # the same heading, wrapped
    w, x, y, z = q.q1, q.q2, q.q3, q.q4
    assert w * w + x * x + y * y + z * z == pytest.approx(1.0, abs=1e-6)
    # The quaternion is the same attitude (ZYX Euler angles back from it, Fossen eq. 2.69).
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    pitch = math.asin(2 * (w * y - z * x))
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    assert (roll, pitch, yaw) == pytest.approx((0.05, 0.1, YAW - 2 * math.pi), abs=0.01)
    assert 0 <= gpi.hdg <= 35999
    assert gpi.hdg == pytest.approx(math.degrees(YAW - 2 * math.pi) * 100.0, abs=100.0)
    assert att.get_srcSystem() == 1 and att.get_srcComponent() == 1


def test_new_streams_are_settable_and_requestable(pair: Pair) -> None:
    s = pair.session
    # The instruments' first readings (1 s of simulated time at most): until then a request
    # for them is TEMPORARILY_REJECTED, as for a state message before the first state.
    s.wait_for({"BATTERY_STATUS", "SCALED_PRESSURE"}, scale(30.0))
    # MAVSDK asks EXTENDED_SYS_STATE at 1 Hz; every new stream is settable and requestable.
    for msg_id, kind in NEW_STREAMS.items():
        assert s.command(511, msg_id, 1e6, timeout=scale(10.0)) == 0, kind
        s.latest.pop(kind, None)
        assert s.command(512, msg_id, timeout=scale(10.0)) == 0, kind
        s.wait_for({kind}, scale(10.0))
    assert s.command(511, 31, 0.0, timeout=scale(10.0)) == 0  # back to its default rate


def test_vfr_hud_altitude_and_landed_state_of_a_submarine(pair: Pair) -> None:
    m = _latest(pair, "VFR_HUD", "ALTITUDE", "EXTENDED_SYS_STATE", "LOCAL_POSITION_NED")
    hud, alt, pos = m["VFR_HUD"], m["ALTITUDE"], m["LOCAL_POSITION_NED"]
    ext = m["EXTENDED_SYS_STATE"]
    assert hud.alt == pytest.approx(-pos.z, abs=0.05) and pos.z == pytest.approx(DEPTH, abs=0.5)
    assert hud.heading == round(math.degrees(YAW - 2 * math.pi)) % 360
    assert hud.throttle == 0 and hud.groundspeed < 0.2 and abs(hud.climb) < 0.2  # disarmed
    for v in (alt.altitude_monotonic, alt.altitude_amsl, alt.altitude_local, alt.altitude_relative):
        assert v == pytest.approx(-pos.z, abs=0.05)  # home at 0 m above sea level
    assert alt.bottom_clearance < 0.0  # the spec's "no measurement": no altimeter
    assert ext.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR  # submerged: in its medium
    assert ext.vtol_state == mavlink.MAV_VTOL_STATE_UNDEFINED


def test_the_depth_sensor_reads_the_hulls_depth(pair: Pair) -> None:
    p = load_vehicle_params()
    m = _latest(pair, "SCALED_PRESSURE", "LOCAL_POSITION_NED")
    sp, pos = m["SCALED_PRESSURE"], m["LOCAL_POSITION_NED"]
    assert sp.get_srcSystem() == 1 and sp.get_srcComponent() == 1  # relayed with our ids
    rho_g = p.water.density_kg_m3 * p.rigid_body.gravity_m_s2
    depth = (sp.press_abs * 100.0 - p.water.surface_pressure_Pa) / rho_g
    # 4 sigma of noise and one step of resolution; the vehicle barely moves in 0.1 s.
    tol = (4 * p.depth_sensor.noise_std_Pa + p.depth_sensor.resolution_Pa) / rho_g + 0.02
    assert depth == pytest.approx(pos.z, abs=tol)
    assert sp.press_diff * 100.0 == pytest.approx(sp.press_abs * 100.0 - 101325.0, abs=1.0)
    assert sp.temperature == round(p.water.temperature_C * 100)


def test_battery_status_and_sys_status_show_the_pack(pair: Pair) -> None:
    p = load_vehicle_params().battery
    m = _latest(pair, "BATTERY_STATUS", "SYS_STATUS")
    bat, sys_ = m["BATTERY_STATUS"], m["SYS_STATUS"]
    assert bat.get_srcSystem() == 1 and bat.get_srcComponent() == 1
    cells = [v for v in bat.voltages if v != 65535]
    assert len(cells) == p.cells
    volts = sum(cells) / 1000.0
    assert p.cells * p.cell_empty_V < volts <= p.cells * p.cell_full_V
    assert 95 <= bat.battery_remaining <= 100  # a fresh pack, the hotel load only
    assert bat.current_battery > 0 and bat.energy_consumed >= 0
    assert bat.charge_state == mavlink.MAV_BATTERY_CHARGE_STATE_OK
    assert sys_.voltage_battery == pytest.approx(volts * 1000.0, abs=50.0)
    assert 95 <= sys_.battery_remaining <= 100
    assert sys_.current_battery > 0


def _bits(pair: Pair) -> tuple[int, int]:
    sys_ = _latest(pair, "SYS_STATUS")["SYS_STATUS"]
    assert sys_.onboard_control_sensors_enabled == sys_.onboard_control_sensors_present
    return sys_.onboard_control_sensors_present, sys_.onboard_control_sensors_health


def _health_soon(pair: Pair, bit: int) -> bool:
    """Whether ``bit`` turns healthy in SYS_STATUS within a deadline (what was queued on the
    session's socket before the change is still the old truth)."""
    s = pair.session
    deadline = time.monotonic() + scale(30.0)
    while time.monotonic() < deadline:
        for msg in s.poll(0.1):
            if msg.get_type() == "SYS_STATUS" and msg.onboard_control_sensors_health & bit:
                return True
    return False


def _mavsdk_health(address: str) -> tuple[Any, Any, Any]:
    """(health, battery, attitude_euler) as MAVSDK 4.1's telemetry plugin shows them."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.telemetry.telemetry import TelemetryAsync

    async def nth(gen: Any, n: int) -> Any:
        k = 0
        async for x in gen:
            k += 1
            if k >= n:
                return x
        return None

    async def run() -> tuple[Any, Any, Any]:
        cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(cfg) as sdk:
            await sdk.add_any_connection(f"udpout://{address}")
            system = await sdk.first_autopilot(timeout_s=scale(30.0))
            tel = TelemetryAsync(system)
            # A few samples in: the first ones are MAVSDK's defaults before SYS_STATUS came.
            health = await asyncio.wait_for(nth(tel.subscribe_health(), 3), scale(30.0))
            battery = await asyncio.wait_for(nth(tel.subscribe_battery(), 3), scale(30.0))
            euler = await asyncio.wait_for(nth(tel.subscribe_attitude_euler(), 3), scale(30.0))
            return health, battery, euler

    return asyncio.run(run())


def test_health_flags_tell_the_truth_and_mavsdk_reads_them(pair: Pair, tmp_path: Path) -> None:
    present, healthy = _bits(pair)
    has = (S.MAV_SYS_STATUS_SENSOR_3D_GYRO | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | S.MAV_SYS_STATUS_SENSOR_3D_MAG | S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | S.MAV_SYS_STATUS_AHRS | S.MAV_SYS_STATUS_SENSOR_BATTERY
           | S.MAV_SYS_STATUS_SENSOR_GPS | S.MAV_SYS_STATUS_PREARM_CHECK)  # fmt: skip
    assert present & has == has
    assert healthy & (has & ~S.MAV_SYS_STATUS_PREARM_CHECK) == has & ~S.MAV_SYS_STATUS_PREARM_CHECK
    assert not healthy & S.MAV_SYS_STATUS_PREARM_CHECK  # no mission, no scenario: not armable
    s = pair.session
    assert s.command(ARM_DISARM, 1.0, timeout=scale(10.0)) == mavlink.MAV_RESULT_DENIED
    health, battery, euler = _mavsdk_health(pair.ctl.address)
    assert not health.is_armable
    assert health.is_global_position_ok and health.is_local_position_ok
    assert health.is_home_position_ok
    assert health.is_gyrometer_calibration_ok and health.is_accelerometer_calibration_ok
    assert 95.0 <= battery.remaining_percent <= 100.0 and 21.0 < battery.voltage_v <= 29.4
    assert -180.0 < euler.yaw_deg <= 180.0
    assert euler.yaw_deg == pytest.approx(math.degrees(YAW - 2 * math.pi), abs=1.0)
    # A mission that plans makes arming possible: the pre-arm check says so exactly then.
    ep = Endpoint.connect(parse_address(pair.ctl.address), sysid=255, compid=190)
    try:
        upload(ep, MISSION, timeout_s=scale(30.0))
    finally:
        ep.close()
    assert _health_soon(pair, S.MAV_SYS_STATUS_PREARM_CHECK)
    assert _mavsdk_health(pair.ctl.address)[0].is_armable
    assert s.command(ARM_DISARM, 1.0, timeout=scale(10.0)) == mavlink.MAV_RESULT_ACCEPTED
    assert s.command(ARM_DISARM, 0.0, timeout=scale(10.0)) == mavlink.MAV_RESULT_ACCEPTED
