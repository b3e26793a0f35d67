"""The parameter protocol against a running auv-controller, through auv-ground param."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from conftest import Processes, auv_ground, scale

from controller_service.gains import load_gains
from controller_service.parameters import IDS


def _ground(*args: str) -> subprocess.CompletedProcess[str]:
    if args[0] == "param":  # the vehicle's answers may wait for a busy machine
        args = (*args, "--timeout", f"{scale(30.0):g}")
    return auv_ground(*args)


@pytest.fixture(scope="module")
def vehicle(module_processes: Processes) -> tuple[str, Path, Path]:
    """A controller following Scenario 2 (armed), so changes land while the law runs."""
    tmp = module_processes.workdir
    saved = tmp / "saved.toml"
    ctl = module_processes.controller("--mission-store", "none", "--scenario", "2",
                                      "--autostart", "--save-gains", str(saved))  # fmt: skip
    module_processes.simulator("--lockstep", "--scenario", "2", "--duration", "100000",
                               port=ctl.vehicle_port)  # fmt: skip
    return ctl.address, saved, tmp


def test_get_set_and_the_list(vehicle) -> None:  # type: ignore[no-untyped-def]
    address, saved, _ = vehicle
    got = _ground("param", "get", "RCH_Z1", "--connect", address)
    assert got.returncode == 0 and got.stdout.strip() == "RCH_Z1 = 5", got.stderr
    res = _ground("param", "set", "RCH_Z1", "4.25", "--connect", address)
    assert res.returncode == 0 and "RCH_Z1 = 4.25" in res.stdout, res.stderr
    assert _ground("param", "get", "rch_z1", "--connect", address).stdout.strip() == "RCH_Z1 = 4.25"
    assert load_gains(saved).reaching.z1 == 4.25  # kept in the --save-gains overlay
    listed = _ground("param", "list", "--connect", address)
    rows = [line.split() for line in listed.stdout.splitlines()]
    assert listed.returncode == 0 and len(rows) == len(IDS)  # every parameter of the table
    assert rows[[r[0] for r in rows].index("RCH_Z1")][:2] == ["RCH_Z1", "4.25"]


@pytest.mark.parametrize(
    ("pid", "value", "reason"),
    [
        ("FNT_ALPHA", "1.5", "FNT_ALPHA = 1.5 not in (0, 1)"),
        ("GDN_UMIN", "3", "GDN_UMIN"),  # above u_max: the cross-check of the gains file
        ("FNT_ALPHA", "0.7", "FNT_ALPHA: disarm to change it"),  # a rebuild, while armed
        ("GDN_ANTIWINDUP", "0.5", "not an integer"),
    ],
)
def test_refused_values_keep_the_old_one_and_say_why(vehicle, pid, value, reason) -> None:  # type: ignore[no-untyped-def]
    address, _, _ = vehicle
    before = _ground("param", "get", pid, "--connect", address).stdout
    res = _ground("param", "set", pid, value, "--connect", address)
    assert res.returncode == 1 and reason in res.stderr, res.stderr
    assert _ground("param", "get", pid, "--connect", address).stdout == before


def test_saved_parameters_load_back_with_gains(vehicle) -> None:  # type: ignore[no-untyped-def]
    address, _, tmp = vehicle
    assert _ground("param", "set", "KIN_KETA_X", "0.75", "--connect", address).returncode == 0
    out = tmp / "dl.toml"
    res = _ground("param", "save", str(out), "--connect", address)
    assert res.returncode == 0, res.stderr
    gains = load_gains(out)
    assert gains.kinematic.kappa_eta[0] == 0.75 and gains.reaching.z1 == 4.25
    assert gains.fontsm == load_gains().fontsm  # the refused changes are not in it
