"""The console scripts, run as the installed programs a user would start."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import run_program

from vehicle_sim.truthlog import COLUMNS, read_table


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return run_program(*args)


@pytest.mark.parametrize(
    ("program", "words"),
    [
        (
            "auv-sim",
            [
                "--open-loop",
                "--truth-log",
                "--scenario",
                "--initial-state",
                "radians",
                "--listen",
                "--lockstep",
                "--realtime",
                "--control-rate",
            ],
        ),
        ("auv-controller", ["sliding mode controller", "--vehicle", "--ground", "--autostart"]),
        ("auv-ground", ["bench", "manoeuvre", "reproduce", "run", "fixed-time"]),
    ],
)
def test_help_explains(program: str, words: list[str]) -> None:
    res = _run(program, "--help")
    assert res.returncode == 0, res.stderr
    for word in words:
        assert word in res.stdout, (word, res.stdout)


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_sim_open_loop_writes_truth_log(tmp_path: Path, suffix: str) -> None:
    log = tmp_path / f"truth{suffix}"
    res = _run(
        "auv-sim",
        "--open-loop",
        "0.5,0.2,0,0",
        "--scenario",
        "2",
        "--seed",
        "3",
        "--duration",
        "5",
        "--dt",
        "0.01",
        "--initial-state",
        "0,0,2,0,0,0",
        "--truth-log",
        str(log),
    )
    assert res.returncode == 0, res.stderr
    table = read_table(log)
    assert set(table) == set(COLUMNS)
    assert len(table["t_s"]) == 501
    np.testing.assert_allclose(table["t_s"], 0.01 * np.arange(501), atol=1e-12)
    assert table["z_m"][0] == 2.0
    assert table["u_m_s"][-1] > 0.3  # it moved forward under thrust
    np.testing.assert_array_equal(table["cmd_thrust"], 0.5)
    np.testing.assert_array_equal(table["cmd_rudder"], 0.2)
    assert np.all(np.abs(table["tau_d_X_N"]) > 0)  # Scenario 2 disturbance was applied
    assert [p.name for p in tmp_path.iterdir()] == [log.name]  # no temporary file left behind


def test_sim_clips_out_of_range_commands_and_says_so(tmp_path: Path) -> None:
    res = _run("auv-sim", "--open-loop", "2,0,0,0", "--duration", "1")
    assert res.returncode == 0, res.stderr
    assert "clipped: 100" in res.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--open-loop", "1,2,3"], "4 comma-separated"),
        (["--open-loop", "0,0,0,0", "--initial-state", "0,0,0,0,nan,0"], "finite"),
        (["--open-loop", "0,0,0,0", "--initial-state", "0,0,0,0,1.5708,0"], "90 deg"),
        (["--open-loop", "0,0,0,0", "--vehicle", "/nonexistent.toml"], "cannot read"),
        (["--open-loop", "0,0,0,0", "--truth-log", "x.txt", "--duration", "0.1"], ".csv or .npz"),
        (["--listen", "localhost"], "HOST:PORT"),
    ],
)
def test_sim_bad_input_is_a_clear_error(args: list[str], message: str, tmp_path: Path) -> None:
    res = run_program("auv-sim", *args, cwd=tmp_path)
    assert res.returncode != 0
    assert message in res.stderr, res.stderr
    assert "Traceback" not in res.stderr


def test_manoeuvre_trims_match_the_moment_balance() -> None:
    res = _run("auv-ground", "manoeuvre")
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()

    def figure(section: str, key: str) -> float:
        start = next(i for i, line in enumerate(lines) if line.startswith(section))
        for line in lines[start + 1 :]:
            if line.strip().startswith(key):
                return float(line.split()[-1])
        raise AssertionError(f"{key} not under {section}")

    pitch = figure("trim at rest, pitch shifter", "pitch (deg)")
    assert pitch < -1.0
    assert math.isclose(
        pitch, figure("trim at rest, pitch shifter", "pitch predicted"), rel_tol=1e-3
    )
    roll = figure("trim at rest, roll masses", "roll (deg)")
    assert roll > 1.0
    assert math.isclose(roll, figure("trim at rest, roll masses", "roll predicted"), rel_tol=1e-3)
    assert figure("turning circle, thrust 0.5, rudder +0.3", "steady yaw rate") > 0
    assert figure("turning circle, thrust 0.5, rudder -0.3", "steady yaw rate") < 0


def test_bench_writes_its_figures(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    res = _run("auv-ground", "bench", "--quick", "--json", str(out))
    assert res.returncode == 0, res.stderr
    figures = json.loads(out.read_text())
    for key in ("plant_step_us", "plant_realtime_factor"):
        assert key in res.stdout
        assert figures[key] > 0 and math.isfinite(figures[key])
