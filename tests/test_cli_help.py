"""``auv-ground``'s command line as a user sees it: every ``--help`` text and every parser's
options, defaults, choices and required arguments, against what the command line printed and
held when these files were captured (tests/data/cli_help/, from commit c132273, before the
parser was split over the command modules).

The help texts are rendered 100 columns wide and compared where the Python that formats them
is the minor version they were captured with (argparse's layout changes between versions);
the parser structure is compared everywhere. A deliberate change to the command line
regenerates the files: ``python tests/test_cli_help.py --write``, and the diff is reviewed.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
from pathlib import Path
from typing import Any

import pytest
from conftest import auv_ground

from ground_tools.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).parent / "data" / "cli_help"
COLUMNS = "100"
CAPTURED_WITH = DATA / "python_version.txt"


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def command_paths(
    parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()
) -> list[tuple[str, ...]]:
    """Every command path, the top level first: (), ("bench",), ..., ("mission", "upload")."""
    out = [prefix]
    for name, sub in _subparsers(parser).items():
        out += command_paths(sub, (*prefix, name))
    return out


def _file_name(path: tuple[str, ...]) -> str:
    return "_".join(("auv-ground", *path)) + ".txt"


def _plain(value: Any) -> Any:
    """A default or a choice as JSON, paths inside the repository relative to it."""
    if isinstance(value, Path):
        if value.is_absolute() and value.is_relative_to(ROOT):
            return f"<repo>/{value.relative_to(ROOT).as_posix()}"
        return f"Path({value.as_posix()!r})"
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return repr(value)


def surface(parser: argparse.ArgumentParser) -> dict[str, Any]:
    """What a parser accepts and what it fills in: enough to see any option, default, choice
    or requirement that changed, and which function each command dispatches to."""
    actions = []
    for a in parser._actions:
        entry: dict[str, Any] = {
            "kind": type(a).__name__, "options": list(a.option_strings), "dest": a.dest,
            "nargs": a.nargs, "const": _plain(a.const), "default": _plain(a.default),
            "type": getattr(a.type, "__name__", None if a.type is None else repr(a.type)),
            "required": a.required, "help": a.help, "metavar": _plain(a.metavar),
        }  # fmt: skip
        if isinstance(a, argparse._SubParsersAction):
            helps = {c.dest: c.help for c in a._choices_actions}
            entry["commands"] = {name: {"help": helps.get(name), **surface(sub)}
                                 for name, sub in a.choices.items()}  # fmt: skip
        else:
            entry["choices"] = None if a.choices is None else _plain(list(a.choices))
        actions.append(entry)
    defaults = {k: _plain(v) for k, v in parser._defaults.items() if k != "func"}
    func = parser._defaults.get("func")
    return {
        "prog": parser.prog,
        "description": parser.description,
        "epilog": parser.epilog,
        "formatter": parser.formatter_class.__name__,  # type: ignore[attr-defined]
        "defaults": defaults,
        "func": None if func is None else func.__name__,
        "actions": actions,
    }


def help_text(path: tuple[str, ...]) -> tuple[int, str, str]:
    """``auv-ground PATH --help`` in this process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    code: int | str | None = None
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main([*path, "--help"])
        except SystemExit as exc:
            code = exc.code
    assert isinstance(code, int), f"auv-ground {' '.join(path)} --help did not exit: {code!r}"
    return code, out.getvalue(), err.getvalue()


def _python() -> str:
    return f"{sys.version_info.major}.{sys.version_info.minor}"


@pytest.fixture
def columns(monkeypatch: pytest.MonkeyPatch) -> None:
    """argparse wraps to the terminal's width, from COLUMNS when it is set."""
    monkeypatch.setenv("COLUMNS", COLUMNS)


def _flat(tree: Any, at: str = "") -> dict[str, Any]:
    """``{"actions[1].commands.ping.actions[2].default": 3.0, ...}``: a difference named."""
    if isinstance(tree, dict):
        out: dict[str, Any] = {}
        for key, value in tree.items():
            out.update(_flat(value, f"{at}.{key}" if at else str(key)))
        return out
    if isinstance(tree, list) and any(isinstance(v, dict) for v in tree):
        out = {f"{at}.len": len(tree)}
        for i, value in enumerate(tree):
            label = value.get("dest", i) if isinstance(value, dict) else i
            out.update(_flat(value, f"{at}[{label}]"))
        return out
    return {at: tree}


def test_the_parser_accepts_and_fills_in_what_it_did() -> None:
    want = json.loads((DATA / "surface.json").read_text(encoding="utf-8"))
    got = surface(build_parser())
    a, b = _flat(want), _flat(got)
    none = "<none>"
    keys = sorted(a.keys() | b.keys())
    changed = [f"{k}: {a.get(k, none)!r} -> {b.get(k, none)!r}"
               for k in keys if a.get(k, none) != b.get(k, none)]  # fmt: skip
    assert not changed, "\n".join(changed)
    assert got == want
    # The commands, in the order the help lists them.
    sub = next(a for a in want["actions"] if a["kind"] == "_SubParsersAction")
    assert [p[0] for p in command_paths(build_parser()) if len(p) == 1] == list(sub["commands"])


@pytest.mark.usefixtures("columns")
def test_every_help_text_is_what_it_was() -> None:
    if CAPTURED_WITH.read_text().strip() != _python():
        pytest.skip(f"help texts captured with Python {CAPTURED_WITH.read_text().strip()}, "
                    f"formatted here by {_python()}; the structure test still runs")  # fmt: skip
    paths = command_paths(build_parser())
    captured = sorted(p.name for p in DATA.glob("auv-ground*.txt"))
    assert sorted(_file_name(p) for p in paths) == captured  # no command added or lost
    for path in paths:
        code, out, err = help_text(path)
        assert (code, err) == (0, ""), path
        want = (DATA / _file_name(path)).read_text(encoding="utf-8")
        assert out == want, f"auv-ground {' '.join(path)} --help changed"


@pytest.mark.usefixtures("columns")
def test_the_installed_script_prints_the_same_help() -> None:
    if CAPTURED_WITH.read_text().strip() != _python():
        pytest.skip("help texts captured with another Python")
    res = auv_ground("--help")  # COLUMNS, set in this process, reaches the child
    assert res.returncode == 0, res.stderr
    assert res.stdout == (DATA / _file_name(())).read_text(encoding="utf-8")


@pytest.mark.parametrize(
    "argv",
    [
        [],  # no command
        ["nope"],
        ["mission"],  # no action
        ["param", "set", "RCH_Z1"],  # no value
        ["reproduce"],  # --scenario is required
        ["reproduce", "--scenario", "3"],
        ["run", "--scenario", "1", "--subcase", "5"],
        ["mode", "dive"],
        ["status", "--timeout", "soon"],
    ],
)
def test_a_command_line_argparse_refuses_exits_2(argv: list[str]) -> None:
    with contextlib.redirect_stderr(io.StringIO()) as err, pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "auv-ground" in err.getvalue() and "error:" in err.getvalue()


@pytest.mark.parametrize(
    "argv",
    [
        ["reproduce", "--scenario", "2", "--duration", "0"],
        ["reproduce", "--scenario", "2", "--current", "1,2"],
        ["reproduce", "--scenario", "2", "--window", "-1"],
        ["run", "--scenario", "2", "--subcase", "2"],
        ["mission", "show", "/nonexistent/plan.toml"],
    ],
)
def test_bad_input_the_command_refuses_exits_2(argv: list[str]) -> None:
    with contextlib.redirect_stderr(io.StringIO()) as err:
        assert main(argv) == 2
    assert err.getvalue().startswith("auv-ground: error: ")


def _write() -> None:
    """Capture the current command line as the reference (a deliberate change only)."""
    os.environ["COLUMNS"] = COLUMNS
    DATA.mkdir(parents=True, exist_ok=True)
    for old in DATA.glob("auv-ground*.txt"):
        old.unlink()
    parser = build_parser()
    for path in command_paths(parser):
        code, out, err = help_text(path)
        assert (code, err) == (0, ""), path
        (DATA / _file_name(path)).write_text(out, encoding="utf-8")
    (DATA / "surface.json").write_text(json.dumps(surface(parser), indent=1) + "\n",
                                       encoding="utf-8")  # fmt: skip
    CAPTURED_WITH.write_text(_python() + "\n", encoding="utf-8")


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/test_cli_help.py --write  (regenerates tests/data/cli_help)")
    _write()
