"""Mission files: TOML (with the helix generator), QGC .plan and .waypoints, against known truth."""

from __future__ import annotations

import json
import math
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from auv_core.mission import plan_file, toml_file, wpl_file
from auv_core.mission.errors import MissionFileError
from auv_core.mission.files import describe_mission, read_mission, write_mission
from auv_core.mission.items import MissionItem, validate
from auv_core.mission.planner import DEFAULT_HOME, mission_limits, plan_mission
from auv_core.trajectories import SCENARIO1_REFERENCE, SCENARIO2_REFERENCE, Helix
from auv_core.vehicle import load_vehicle_params
from controller_service.gains import load_gains

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"
ACCEPTED = 0  # MAV_MISSION_ACCEPTED


def assert_same_items(a: list[MissionItem], b: list[MissionItem]) -> None:
    """Item for item, field for field, NaN equal to NaN."""
    assert len(a) == len(b)
    for u, v in zip(a, b, strict=True):
        for f in fields(MissionItem):
            x, y = getattr(u, f.name), getattr(v, f.name)
            both_nan = (
                isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y)
            )
            assert both_nan or x == y, (u.seq, f.name, x, y)


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# --- the generator ---------------------------------------------------------------------------


def _helix_toml(**overrides: object) -> str:
    keys = {"kind": '"helix"', "radius_m": 30.0, "omega_rad_s": 0.04, "y_offset_m": 25.0,
            "descent_m_s": 0.1, "duration_s": 200.0, "period_s": 10.0}  # fmt: skip
    keys.update(overrides)
    return "[generator]\n" + "".join(f"{k} = {v}\n" for k, v in keys.items() if v is not None)


@pytest.mark.parametrize(
    ("name", "ref"), [("scenario1", SCENARIO1_REFERENCE), ("scenario2", SCENARIO2_REFERENCE)]
)
def test_shipped_scenarios_sample_the_paper_helix(name: str, ref: Helix) -> None:
    items = read_mission(MISSIONS / f"{name}.toml")
    assert len(items) == 1 + 101  # one speed, waypoints at t = 0, 10, ..., 1000 s
    speed = items[0]
    assert (speed.command, speed.param1, speed.param3) == (178, 1.0, -1.0)
    assert speed.param2 == pytest.approx(
        math.sqrt((ref.radius_m * ref.omega_rad_s) ** 2 + ref.descent_m_s**2), rel=1e-12
    )
    wps = items[1:]
    assert all(it.command == 16 and it.frame == 1 for it in wps)
    for it, t in ((wps[0], 0.0), (wps[50], 500.0), (wps[-1], 1000.0)):
        p = np.array([it.x / 1e4, it.y / 1e4, it.z])
        assert np.linalg.norm(p - ref.sample(t).eta_d[:3]) < 1e-4
    assert [it.current for it in items] == [1] + [0] * 101
    assert all(it.autocontinue == 1 for it in items)
    w = wps[7]
    assert (w.param1, w.param2, w.param3) == (0.0, 1.0, 0.0) and math.isnan(w.param4)


def test_generator_count_endpoints_and_speed(tmp_path: Path) -> None:
    ref = Helix(radius_m=30.0, omega_rad_s=0.04, y_offset_m=25.0, descent_m_s=0.1)
    path = _write(tmp_path, "h.toml", _helix_toml(duration_s=95.0, period_s=10.0))
    items = read_mission(path)
    # t = 0, 10, ..., 90 and the endpoint 95: 11 waypoints after the speed.
    assert len(items) == 12
    assert items[0].param2 == pytest.approx(math.hypot(1.2, 0.1), rel=1e-12)
    first, last = items[1], items[-1]
    assert (
        np.linalg.norm([first.x / 1e4, first.y / 1e4, first.z] - ref.sample(0.0).eta_d[:3]) < 1e-4
    )
    assert np.linalg.norm([last.x / 1e4, last.y / 1e4, last.z] - ref.sample(95.0).eta_d[:3]) < 1e-4
    assert last.z == pytest.approx(9.5)


def test_preset_keys_can_be_overridden(tmp_path: Path) -> None:
    path = _write(tmp_path, "p.toml", 'acceptance_m = 2.5\n[generator]\npreset = "scenario2"\n'
                  "period_s = 50.0\nduration_s = 200.0\nradius_m = 50.0\n")  # fmt: skip
    items = read_mission(path)
    assert len(items) == 1 + 5
    assert items[0].param2 == pytest.approx(math.hypot(50.0 * 0.01, 0.1))
    assert items[-1].x == round(50.0 * math.sin(2.0) * 1e4)
    assert items[-1].y == round((50.0 * math.cos(2.0) - 95.0) * 1e4)
    assert all(it.param2 == 2.5 for it in items[1:])


def test_spline_through_scenario2_toml_lasts_1000_s() -> None:
    plan = plan_mission(read_mission(MISSIONS / "scenario2.toml"), DEFAULT_HOME)
    assert len(plan.points) == 101 and len(plan.path.speeds) == 100
    assert not np.any(plan.path.dwell_s)
    assert plan.duration_s == pytest.approx(1000.0, abs=0.5)


# --- explicit waypoint lists -----------------------------------------------------------------


def test_square_local_items() -> None:
    items = read_mission(MISSIONS / "square_local.toml")
    cmds = [it.command for it in items]
    assert cmds == [178, 16, 16, 19, 16, 16, 178, 16, 178, 16]
    loiter, wp = items[3], items[2]
    assert loiter.param1 == 30.0 and (loiter.x, loiter.y, loiter.z) == (wp.x, wp.y, wp.z)
    assert items[5].x == 400_000 and items[5].y == 400_000 and items[6].param2 == 1.5
    assert items[-1].param2 == 0.5  # its own acceptance radius
    plan = plan_mission(items, DEFAULT_HOME)
    # The 1.5 m/s of waypoint (40, 40) comes after it: it sets the leg leaving it.
    assert list(plan.path.speeds) == [1.0, 1.0, 1.0, 1.5, 1.0]
    assert tuple(plan.points[3]) == (40.0, 40.0, 5.0)
    # The loiter (item 3) orbits its waypoint (item 2) for 30 s at least, adding no point of
    # its own: the reference keeps moving, it never waits.
    assert plan.seqs == (1, 2, 4, 5, 7, 9)
    assert not np.any(plan.path.dwell_s)
    assert plan.path.loop_s[1] >= 30.0 and not np.any(np.delete(plan.path.loop_s, 1))
    assert plan.path.corners[0].kind == "loop"


def test_global_waypoints(tmp_path: Path) -> None:
    path = _write(tmp_path, "g.toml", 'frame = "global"\nspeed_m_s = 1.2\nwaypoints = [\n'
                  "  { lat_deg = 43.25, lon_deg = 5.3, depth_m = 3.0 },\n"
                  "{ lat_deg = -43.2512345, lon_deg = -5.3012345, depth_m = 10, loiter_s = 5 },\n"
                  "]\n")  # fmt: skip
    items = read_mission(path)
    assert [(it.command, it.frame) for it in items] == [(178, 6), (16, 6), (16, 6), (19, 6)]
    assert (items[1].x, items[1].y, items[1].z) == (432_500_000, 53_000_000, -3.0)
    assert (items[2].x, items[2].y, items[2].z) == (-432_512_345, -53_012_345, -10.0)
    assert items[3].param1 == 5.0 and items[3].x == items[2].x
    assert "global-frame" in describe_mission(items)


def test_describe_adds_length_and_duration() -> None:
    text = describe_mission(read_mission(MISSIONS / "square_local.toml"))
    assert text.startswith("10 items")
    assert "path: 160.4 m of straight legs" in text  # sqrt(20^2 + 4^2) + 20 + 3 x 40
    assert "94 s of it loitering" in text  # its 30 s loiter: the shortest orbit of 30 m
    text = describe_mission(read_mission(MISSIONS / "scenario2.toml"))
    assert "duration: 1000.0 s" in text


# --- round trips -----------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".toml", ".plan", ".waypoints", ".txt"])
@pytest.mark.parametrize("source", ["square_local.toml", "scenario1.toml", "harbour_global.plan"])
def test_round_trip(tmp_path: Path, source: str, suffix: str) -> None:
    items = read_mission(MISSIONS / source)
    out = tmp_path / f"copy{suffix}"
    write_mission(out, items)
    assert_same_items(read_mission(out), items)
    assert not list(tmp_path.glob("*.partial"))  # written atomically, nothing left behind


def test_toml_round_trip_of_global_speeds_and_loiters(tmp_path: Path) -> None:
    src = _write(tmp_path, "g.toml", 'frame = "global"\nspeed_m_s = 0.7\nacceptance_m = 3\n'
                 "[[waypoints]]\nlat_deg = 43.25\nlon_deg = 5.3\ndepth_m = 0\nloiter_s = 12.5\n"
                 "[[waypoints]]\nlat_deg = 43.26\nlon_deg = 5.31\ndepth_m = 4.25\n"
                 "speed_m_s = 2\nacceptance_m = 0.25\n"
                 "[[waypoints]]\nlat_deg = 43.27\nlon_deg = 5.32\ndepth_m = 6\n")  # fmt: skip
    items = read_mission(src)
    assert [it.command for it in items] == [178, 16, 19, 16, 178, 16]
    out = tmp_path / "back.toml"
    write_mission(out, items)
    assert_same_items(read_mission(out), items)


def test_shipped_waypoints_file_matches_its_toml() -> None:
    assert_same_items(read_mission(MISSIONS / "scenario2.waypoints"),
                      read_mission(MISSIONS / "scenario2.toml"))  # fmt: skip


def test_written_plan_has_qgc_fields(tmp_path: Path) -> None:
    items = read_mission(MISSIONS / "harbour_global.plan")
    out = tmp_path / "h.plan"
    write_mission(out, items)
    doc = json.loads(out.read_text())
    assert (doc["fileType"], doc["version"], doc["groundStation"]) == ("Plan", 1, "auv-stack")
    m = doc["mission"]
    assert (m["version"], m["firmwareType"], m["vehicleType"]) == (2, 0, 12)
    assert m["cruiseSpeed"] == m["hoverSpeed"] == 1.0
    assert m["plannedHomePosition"] == [
        43.25,
        5.3,
        0.0,
    ]  # the first global waypoint, at the surface
    assert doc["geoFence"] == {"circles": [], "polygons": [], "version": 2}
    assert doc["rallyPoints"] == {"points": [], "version": 2}
    wp = m["items"][1]
    assert wp["params"][3] is None and wp["params"][4:] == [43.25, 5.3, -3.0]
    assert [it["doJumpId"] for it in m["items"]] == list(range(1, len(items) + 1))
    write_mission(out, items, home=(43.0, 5.0, 1.0))
    assert json.loads(out.read_text())["mission"]["plannedHomePosition"] == [43.0, 5.0, 1.0]


QGC_PLAN = {
    "fileType": "Plan",
    "geoFence": {"circles": [], "polygons": [], "version": 2},
    "groundStation": "QGroundControl",
    "mission": {
        "cruiseSpeed": 15, "firmwareType": 12, "globalPlanAltitudeMode": 1, "hoverSpeed": 5,
        "items": [
            {"AMSLAltAboveTerrain": None, "Altitude": -4, "AltitudeMode": 1, "autoContinue": True,
             "command": 16, "doJumpId": 1, "frame": 6,
             "params": [0, 0, 0, None, 47.3977419, 8.5455938, -4], "type": "SimpleItem"},
            {"autoContinue": True, "command": 178, "doJumpId": 2, "frame": 6,
             "params": [1, 1.5, -1, 0, 0, 0, 0], "type": "SimpleItem"},
            {"autoContinue": False, "command": 16, "doJumpId": 3, "frame": 1,
             "params": [2, 1, 0, None, 30.25, -12.5, 3.5], "type": "SimpleItem"},
        ],
        "plannedHomePosition": [47.3977419, 8.545594, 487.989], "vehicleType": 12, "version": 2,
    },
    "rallyPoints": {"points": [], "version": 2},
    "version": 1,
}  # fmt: skip


def test_reads_a_qgc_plan(tmp_path: Path) -> None:
    items = read_mission(_write(tmp_path, "qgc.plan", json.dumps(QGC_PLAN)))
    assert len(items) == 3
    a, b, c = items
    assert (a.seq, a.frame, a.command, a.current, a.autocontinue) == (0, 6, 16, 1, 1)
    assert (a.x, a.y, a.z) == (473_977_419, 85_455_938, -4.0)
    assert math.isnan(a.param4)  # null
    assert (b.command, b.param1, b.param2, b.param3, b.current) == (178, 1.0, 1.5, -1.0, 0)
    assert (c.frame, c.x, c.y, c.z, c.param1, c.autocontinue) == (1, 302_500, -125_000, 3.5, 2.0, 0)
    assert all(validate(it) == ACCEPTED for it in items)


# --- shipped files ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "path", sorted(p for p in MISSIONS.iterdir() if p.suffix != ".md"), ids=lambda p: p.name
)
def test_every_shipped_mission_reads_and_validates(path: Path) -> None:
    items = read_mission(path)
    assert len(items) >= 3
    assert [it.seq for it in items] == list(range(len(items)))
    assert all(validate(it) == ACCEPTED for it in items), [validate(it) for it in items]


def test_harbour_plan_is_as_described() -> None:
    items = read_mission(MISSIONS / "harbour_global.plan")
    wps = [it for it in items if it.command == 16]
    assert 4 <= len(wps) <= 6
    assert any(it.command == 178 for it in items[1:])  # a speed change along the way
    for it in wps:
        assert it.frame == 6
        assert abs(it.x / 1e7 - 43.25) < 0.01 and abs(it.y / 1e7 - 5.30) < 0.01
        assert 3.0 <= -it.z <= 10.0


# --- errors ----------------------------------------------------------------------------------

_LOCAL = 'frame = "local_ned"\nspeed_m_s = 1.0\n'
_TWO = "{ north_m = 0, east_m = 0, down_m = 1 },\n{ north_m = 10, east_m = 0, down_m = 1 },\n"


@pytest.mark.parametrize(
    ("text", "key"),
    [
        (_LOCAL + "colour = 1\nwaypoints = [\n" + _TWO + "]\n", "colour"),
        (
            _LOCAL
            + "waypoints = [\n"
            + _TWO
            + "{ north_m = 1, east_m = 0, down_m = 1, up = 2 }]\n",
            "waypoints[2].up",
        ),
        (
            _LOCAL + "waypoints = [\n" + _TWO + "{ lat_deg = 1, lon_deg = 0, depth_m = 1 }]\n",
            "waypoints[2].lat_deg",
        ),
        (
            _LOCAL + "waypoints = [\n{ north_m = nan, east_m = 0, down_m = 1 },\n" + _TWO + "]\n",
            "waypoints[0].north_m",
        ),
        (
            _LOCAL + "waypoints = [\n" + _TWO + "{ north_m = 5, east_m = inf, down_m = 1 }]\n",
            "waypoints[2].east_m",
        ),
        (
            _LOCAL + "waypoints = [\n{ north_m = 0, east_m = 0 },\n" + _TWO + "]\n",
            "waypoints[0].down_m",
        ),
        ('frame = "local_ned"\nspeed_m_s = 5.5\nwaypoints = [\n' + _TWO + "]\n", "speed_m_s"),
        ('frame = "local_ned"\nspeed_m_s = 0\nwaypoints = [\n' + _TWO + "]\n", "speed_m_s"),
        ('frame = "local_ned"\nwaypoints = [\n' + _TWO + "]\n", "speed_m_s"),
        ('frame = "ecef"\nspeed_m_s = 1\nwaypoints = [\n' + _TWO + "]\n", "frame"),
        ("speed_m_s = 1\nwaypoints = [\n" + _TWO + "]\n", "frame"),
        (_LOCAL + "waypoints = [\n{ north_m = 0, east_m = 0, down_m = 1 }]\n", "waypoints"),
        (
            _LOCAL + "waypoints = [\n" + _TWO + "{ north_m = 9, east_m = 0, down_m = 1, "
            "speed_m_s = -1 }]\n",
            "waypoints[2].speed_m_s",
        ),
        (
            _LOCAL + "waypoints = [\n" + _TWO + "{ north_m = 9, east_m = 0, down_m = 1, "
            "loiter_s = 0 }]\n",
            "waypoints[2].loiter_s",
        ),
        (
            _LOCAL + "waypoints = [\n" + _TWO + "{ north_m = 9, east_m = 0, down_m = 1, "
            "acceptance_m = -1 }]\n",
            "waypoints[2].acceptance_m",
        ),
        (
            _LOCAL + "waypoints = [\n" + _TWO + "{ north_m = 10, east_m = 0, down_m = 1 }]\n",
            "waypoints[2].north_m",
        ),
        (
            _LOCAL
            + "waypoints = [\n{ north_m = 0, east_m = 0, down_m = 1, speed_m_s = 2 },\n"
            + _TWO
            + "]\n",
            "waypoints[0].speed_m_s",
        ),
        (
            'frame = "global"\nspeed_m_s = 1\nwaypoints = [\n{ lat_deg = 91, lon_deg = 0, '
            "depth_m = 1 },\n{ lat_deg = 0, lon_deg = 0, depth_m = 1 }]\n",
            "waypoints[0].lat_deg",
        ),
        (
            'frame = "global"\nspeed_m_s = 1\nwaypoints = [\n{ lat_deg = 1, lon_deg = 0, '
            "depth_m = -1 },\n{ lat_deg = 0, lon_deg = 0, depth_m = 1 }]\n",
            "waypoints[0].depth_m",
        ),
        (_LOCAL + "waypoints = [\n" + _TWO + ']\n[generator]\npreset = "scenario1"\n', "waypoints"),
        (_helix_toml(period_s=0.0), "generator.period_s"),
        (_helix_toml(period_s=-1.0), "generator.period_s"),
        (_helix_toml(duration_s=0.0), "generator.duration_s"),
        (_helix_toml(duration_s="nan"), "generator.duration_s"),
        (_helix_toml(radius_m=None), "generator.radius_m"),
        (_helix_toml(radius_m=-3.0), "generator.radius_m"),
        (_helix_toml(omega_rad_s=0.0), "generator.omega_rad_s"),
        (_helix_toml(omega_rad_s=1.0), "generator.radius_m, omega_rad_s, descent_m_s"),
        (_helix_toml(kind='"lemniscate"'), "generator.kind"),
        (_helix_toml(kind=None), "generator.kind"),
        (_helix_toml(pitch=3), "generator.pitch"),
        (_helix_toml(period_s=1e-3), "generator.period_s"),
        ('[generator]\npreset = "scenario9"\n', "generator.preset"),
        ('speed_m_s = 1\n[generator]\npreset = "scenario1"\n', "speed_m_s"),
        ("waypoints = [\n", "not valid TOML"),
    ],
)
def test_toml_errors_name_the_file_and_key(tmp_path: Path, text: str, key: str) -> None:
    path = _write(tmp_path, "bad.toml", text)
    with pytest.raises(MissionFileError) as info:
        read_mission(path)
    assert str(path) in str(info.value)
    assert f": {key}" in str(info.value)


def test_every_format_raises_the_one_mission_file_error() -> None:
    for module in (toml_file, plan_file, wpl_file):
        assert module.MissionFileError is MissionFileError


def _plan_with(item: dict[str, object]) -> str:
    doc = json.loads(json.dumps(QGC_PLAN))
    doc["mission"]["items"].insert(1, item)
    return json.dumps(doc)


@pytest.mark.parametrize(
    ("text", "where"),
    [
        (
            _plan_with({"type": "ComplexItem", "complexItemType": "survey", "version": 5}),
            "mission.items[1]: ComplexItem 'survey'",
        ),
        (_plan_with({"type": "Fancy"}), "mission.items[1].type"),
        (
            _plan_with({"type": "SimpleItem", "command": 16, "frame": 6, "params": [0, 0, 0]}),
            "mission.items[1].params",
        ),
        (
            _plan_with(
                {
                    "type": "SimpleItem",
                    "command": 16,
                    "frame": 6,
                    "params": [0, 0, 0, 0, None, 5.3, -2],
                }
            ),
            "mission.items[1].params[4]",
        ),
        (
            _plan_with(
                {
                    "type": "SimpleItem",
                    "command": "16",
                    "frame": 6,
                    "params": [0, 0, 0, 0, 43, 5.3, -2],
                }
            ),
            "mission.items[1].command",
        ),
        (
            _plan_with({"type": "SimpleItem", "frame": 6, "params": [0] * 7}),
            "mission.items[1].command",
        ),
        (json.dumps({"fileType": "Mission"}), "fileType"),
        (
            json.dumps({"fileType": "Plan", "version": 1, "mission": {"version": 1, "items": []}}),
            "mission.version",
        ),
        (json.dumps({"fileType": "Plan", "version": 1}), "mission"),
        ("{ not json", "not valid JSON"),
    ],
)
def test_plan_errors_name_the_file_and_item(tmp_path: Path, text: str, where: str) -> None:
    path = _write(tmp_path, "bad.plan", text)
    with pytest.raises(MissionFileError) as info:
        read_mission(path)
    assert f"{path}: {where}" in str(info.value)


def test_unknown_suffix_and_missing_file(tmp_path: Path) -> None:
    for name in ("m.json", "mission"):
        with pytest.raises(MissionFileError, match="unknown mission file type"):
            read_mission(tmp_path / name)
        with pytest.raises(MissionFileError, match="unknown mission file type"):
            write_mission(tmp_path / name, [])
    with pytest.raises(MissionFileError, match="cannot read"):
        read_mission(tmp_path / "absent.toml")
    with pytest.raises(MissionFileError, match=r"\.plan files only"):
        write_mission(tmp_path / "m.toml", [], home=(0.0, 0.0, 0.0))


def _wp(seq: int, **kw: object) -> MissionItem:
    base = dict(seq=seq, frame=1, command=16, current=int(seq == 0), autocontinue=1, param1=0.0,
                param2=1.0, param3=0.0, param4=math.nan, x=seq * 10_000, y=0, z=1.0)  # fmt: skip
    base.update(kw)
    return MissionItem(**base)  # type: ignore[arg-type]


def _speed(seq: int, v: float = 1.0) -> MissionItem:
    return _wp(seq, command=178, param1=1.0, param2=v, param3=-1.0, param4=0.0, x=0, z=0.0)


@pytest.mark.parametrize(
    ("items", "match"),
    [
        ([_speed(0), _wp(1), _wp(2, command=21)], "item 2: command 21 has no TOML form"),
        ([_speed(0), _wp(1), _wp(2, frame=5)], "item 2: frame 5 has no TOML form"),
        ([_wp(0), _wp(1), _wp(2)], "item 0: a TOML mission starts with its DO_CHANGE_SPEED"),
        ([_speed(0), _wp(1), _wp(2, param1=3.0)], "item 2: its param1"),
        ([_speed(0), _wp(1), _wp(2), _speed(3)], "last waypoint has no leg to set"),
        ([_speed(0), _speed(1), _wp(2), _wp(3)], "item 1: command 178 before the first"),
        ([_speed(0), _wp(1), _wp(2, autocontinue=0)], "item 2: its autocontinue"),
    ],
)
def test_toml_writer_refuses_what_it_cannot_express(
    tmp_path: Path, items: list[MissionItem], match: str
) -> None:
    out = tmp_path / "m.toml"
    with pytest.raises(MissionFileError, match=match) as info:
        write_mission(out, items)
    assert ".waypoints" in str(info.value)
    assert not out.exists() and not list(tmp_path.glob("*.partial"))
    write_mission(tmp_path / "m.waypoints", items)  # what the message points to works
    assert_same_items(read_mission(tmp_path / "m.waypoints"), items)


def _straight(first_seq: int) -> list[MissionItem]:
    """Three waypoints in a line, 82.4 m from the first to the last."""
    return [_wp(first_seq + k, current=int(first_seq + k == 0), x=round(n * 1e4))
            for k, n in enumerate((0.0, 40.0, 82.4))]  # fmt: skip


@pytest.mark.parametrize(
    "items",
    [[_speed(0, -1.0), *_straight(1)], _straight(0)],
    ids=["speed -1 (no change)", "no speed item"],
)
def test_show_gives_the_duration_the_controller_plans(items: list[MissionItem]) -> None:
    """``mission show`` and the controller ran two planners once, and the copy said "not known"
    for a speed of -1 or no speed item, where the controller flies at DEFAULT_SPEED (1 m/s)."""
    from controller_service.autopilot import Autopilot

    limits = mission_limits(load_vehicle_params(), load_gains().guidance.u_max_m_s)
    planned = Autopilot(home=DEFAULT_HOME, mission=items, limits=limits).plan
    assert planned is not None
    assert planned.duration_s == pytest.approx(82.4, abs=1e-9)  # 82.4 m at 1 m/s
    text = describe_mission(items, limits=limits)
    assert f"duration: {planned.duration_s:.1f} s along the path" in text
    assert "duration: 82.4 s" in text and "not known" not in text


def test_show_plans_a_global_mission_around_the_home_it_is_given() -> None:
    items = read_mission(MISSIONS / "harbour_global.plan")
    plan = plan_mission(items, DEFAULT_HOME)
    text = describe_mission(items, home=DEFAULT_HOME)
    assert f"duration: {plan.duration_s:.1f} s along the path ({plan.path.length_m:.1f} m" in text


def test_show_says_when_the_vehicle_would_refuse_a_mission() -> None:
    limits = mission_limits(load_vehicle_params(), load_gains().guidance.u_max_m_s)
    fast = limits.max_speed_m_s + 0.5
    text = describe_mission([_speed(0, fast), *_straight(1)], limits=limits)
    assert f"refused: the vehicle would not take it (item 0: speed {fast:.1f} m/s above" in text
    assert "duration:" not in text
