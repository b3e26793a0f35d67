"""Import boundaries between the packages, checked statically with ast (one also at run time)."""

from __future__ import annotations

import ast
import subprocess
import sys
from collections import deque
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


def imported_modules(path: Path) -> set[str]:
    """Dotted names of the modules ``path`` imports (absolute, relative and importlib).

    ``from a.b import c`` gives ``a.b`` and ``a.b.c``: c may be a module or a name in a.b.
    """
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                assert node.module is not None
                base = node.module.split(".")
            else:
                pkg = _package_of(path)
                base = pkg[: len(pkg) - (node.level - 1)] if node.level > 1 else pkg
                base = base + (node.module.split(".") if node.module else [])
            if base:
                names.add(".".join(base))
                names.update(".".join([*base, alias.name]) for alias in node.names)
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
                names.add(node.args[0].value)
    return names


def imported_top_level(path: Path) -> set[str]:
    """Top-level module names imported by ``path`` (absolute, relative and importlib)."""
    return {name.split(".")[0] for name in imported_modules(path)}


def _module_file(name: str) -> Path | None:
    """The file of a module of this project (None for other packages and for plain names)."""
    base = ROOT.joinpath(*name.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def reached_imports(path: Path) -> dict[str, list[str]]:
    """Every module that importing ``path`` imports, directly or through the project's own
    modules (and the packages above each, whose ``__init__`` runs first), with one chain of
    imports that leads to it."""
    start = _module_name(path)
    chains: dict[str, list[str]] = {start: [start]}
    todo = deque([start])
    while todo:
        name = todo.popleft()
        file = _module_file(name)
        if file is None:
            continue
        parts = name.split(".")
        parents = [".".join(parts[:k]) for k in range(1, len(parts))]
        for found in sorted(imported_modules(file)) + parents:
            if found not in chains:
                chains[found] = [*chains[name], found]
                todo.append(found)
    return chains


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


def test_scanner_follows_imports_through_the_project() -> None:
    """The transitive scan: auv_core.link.mission_server reaches pymavlink (directly, and through
    auv_core.link.codec); relative imports are resolved; a package's __init__ is reached."""
    chains = reached_imports(ROOT / "auv_core" / "link" / "mission_server.py")
    assert "pymavlink.dialects.v20" in chains and "auv_core.link" in chains
    assert "auv_core.mission.items" in chains  # through codec, or directly
    probe = ROOT / "auv_core" / "mission" / "items.py"
    assert reached_imports(probe)["auv_core.mission.items"] == ["auv_core.mission.items"]
    assert imported_modules(ROOT / "auv_core" / "link" / "codec.py") >= {
        "auv_core.mission.items", "auv_core.mission.items.MissionItem", "pymavlink.dialects.v20"
    }  # fmt: skip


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


MISSION_MODULES = _python_files("auv_core/mission")


def test_the_mission_package_has_modules() -> None:
    names = {p.name for p in MISSION_MODULES}
    assert {"__init__.py", "items.py", "planner.py", "path.py", "files.py"} <= names


@pytest.mark.parametrize("path", MISSION_MODULES, ids=lambda p: p.name)
def test_the_mission_package_never_reaches_pymavlink(path: Path) -> None:
    """auv_core.mission is the wire-free side of missions (issue 13): none of its modules may
    import pymavlink, directly or through any module of the project (auv_core.link would)."""
    chains = reached_imports(path)
    bad = {name: " -> ".join(chain) for name, chain in chains.items()
           if name.split(".")[0] == "pymavlink" or name.startswith("auv_core.link")}  # fmt: skip
    assert not bad, bad


def test_importing_the_mission_package_loads_no_pymavlink() -> None:
    """The same, at run time: every module of auv_core.mission imported in a fresh interpreter."""
    names = [_module_name(p) for p in MISSION_MODULES]
    code = (f"import importlib, sys\nfor n in {names!r}:\n    importlib.import_module(n)\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'pymavlink'"
            " or m.startswith('auv_core.link')))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT)  # fmt: skip
    assert out.stdout.strip() == "[]", out.stdout


#: The parameter table and the declarations it is built from (issue 13): wire-free too; the
#: parameter protocol (auv_core/link/param_protocol.py) is the only thing that encodes them.
PARAMETER_TABLE = [ROOT / "controller_service" / "parameters.py",
                   ROOT / "controller_service" / "gains.py"]  # fmt: skip


@pytest.mark.parametrize("path", PARAMETER_TABLE, ids=lambda p: p.name)
def test_the_parameter_table_never_reaches_pymavlink(path: Path) -> None:
    chains = reached_imports(path)
    bad = {name: " -> ".join(chain) for name, chain in chains.items()
           if name.split(".")[0] == "pymavlink" or name.startswith("auv_core.link")}  # fmt: skip
    assert not bad, bad
    assert "controller_service.gains" in chains or path.name == "gains.py"  # it saw the imports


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
