"""Import boundaries between the packages, checked statically with ast."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# auv_core is the shared, pure model: no I/O, no concurrency, no telemetry.
CORE_FORBIDDEN = {"pymavlink", "rerun", "socket", "threading", "asyncio", "subprocess"}
# auv_core/link/ is the wire seam (DESIGN.md §2): MAVLink endpoints need pymavlink and sockets.
CORE_LINK_ALLOWED = {"pymavlink", "socket"}


def _python_files(package: str) -> list[Path]:
    files = sorted((ROOT / package).rglob("*.py"))
    return [f for f in files if "__pycache__" not in f.parts]


def _package_of(path: Path) -> list[str]:
    rel = path.relative_to(ROOT).with_suffix("")
    return list(rel.parts[:-1])  # the package holding the module (or the __init__ itself)


def imported_top_level(path: Path) -> set[str]:
    """Top-level module names imported by ``path`` (absolute, relative and importlib)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                assert node.module is not None
                names.add(node.module.split(".")[0])
            else:
                pkg = _package_of(path)
                base = pkg[: len(pkg) - (node.level - 1)] if node.level > 1 else pkg
                if base:
                    names.add(base[0])
        elif isinstance(node, ast.Call):
            func = node.func
            is_dynamic = (isinstance(func, ast.Name) and func.id == "__import__") or (
                isinstance(func, ast.Attribute) and func.attr == "import_module"
            )
            if (
                is_dynamic
                and node.args
                and isinstance(node.args[0], ast.Constant)
                and isinstance(node.args[0].value, str)
            ):
                names.add(node.args[0].value.split(".")[0])
    return names


def test_packages_exist() -> None:
    for package in ("auv_core", "vehicle_sim", "controller_service", "ground_tools"):
        assert (ROOT / package / "__init__.py").is_file(), package
    assert len(_python_files("auv_core")) >= 4


def test_scanner_sees_imports(tmp_path: Path) -> None:
    """The scanner itself: every import form is found."""
    src = tmp_path / "probe.py"
    src.write_text(
        "import socket\n"
        "import os.path as p\n"
        "from threading import Thread\n"
        "from asyncio.events import get_event_loop\n"
        "def f():\n"
        "    import subprocess\n"
        "    import importlib\n"
        "    importlib.import_module('rerun.sdk')\n"
        "    __import__('pymavlink')\n",
        encoding="utf-8",
    )
    found = imported_top_level(src)
    assert {"socket", "os", "threading", "asyncio", "subprocess", "rerun", "pymavlink"} <= found


@pytest.mark.parametrize("path", _python_files("auv_core"), ids=lambda p: p.name)
def test_auv_core_has_no_io_or_concurrency(path: Path) -> None:
    rel = path.relative_to(ROOT / "auv_core")
    forbidden = set(CORE_FORBIDDEN)
    if rel.parts[0] == "link":
        forbidden -= CORE_LINK_ALLOWED
    bad = imported_top_level(path) & forbidden
    assert not bad, f"auv_core/{rel} imports {sorted(bad)}"


@pytest.mark.parametrize("path", _python_files("auv_core"), ids=lambda p: p.name)
def test_auv_core_imports_no_application_package(path: Path) -> None:
    bad = imported_top_level(path) & {"vehicle_sim", "controller_service", "ground_tools"}
    assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


@pytest.mark.parametrize(
    ("package", "other"),
    [("vehicle_sim", "controller_service"), ("controller_service", "vehicle_sim")],
)
def test_simulator_and_controller_are_independent(package: str, other: str) -> None:
    offenders = {
        str(path.relative_to(ROOT)): sorted(imported_top_level(path) & {other})
        for path in _python_files(package)
        if other in imported_top_level(path)
    }
    assert not offenders, offenders


def test_pymavlink_is_imported_only_by_the_wire_seam() -> None:
    offenders = [
        str(path.relative_to(ROOT))
        for package in ("auv_core", "vehicle_sim", "controller_service", "ground_tools")
        for path in _python_files(package)
        if "pymavlink" in imported_top_level(path)
        and path.relative_to(ROOT).parts[:2] != ("auv_core", "link")
    ]
    assert not offenders, offenders
    assert "pymavlink" in imported_top_level(ROOT / "auv_core" / "link" / "codec.py")


RERUN_USERS = {
    ("controller_service", "telemetry.py"),  # the telemetry tap
    ("ground_tools", "recordings.py"),  # reading recordings back, the viewer, truth after a run
}


def test_rerun_is_imported_only_by_the_telemetry_tap_and_the_recording_reader() -> None:
    offenders = [
        str(path.relative_to(ROOT))
        for package in ("auv_core", "vehicle_sim", "controller_service", "ground_tools")
        for path in _python_files(package)
        if "rerun" in imported_top_level(path) and path.relative_to(ROOT).parts not in RERUN_USERS
    ]
    assert not offenders, offenders
    assert "rerun" in imported_top_level(ROOT / "controller_service" / "telemetry.py")


def test_the_packages_import_nothing_from_the_tests() -> None:
    """The numpy oracle (tests/oracle) checks the controller; the product never runs it."""
    test_modules = {"tests", "oracle", "conftest"} | {p.stem for p in (ROOT / "tests").glob("*.py")}
    offenders = {
        str(path.relative_to(ROOT)): sorted(imported_top_level(path) & test_modules)
        for package in ("auv_core", "vehicle_sim", "controller_service", "ground_tools")
        for path in _python_files(package)
        if imported_top_level(path) & test_modules
    }
    assert not offenders, offenders
    assert "oracle" in imported_top_level(ROOT / "tests" / "test_oracle.py")  # the scan sees it
