"""auv_core.files.write_atomic: the old content or the new one, whole, and nothing left behind;
and the one place the project writes a file by renaming a temporary one over it."""

from __future__ import annotations

import ast
import os
import stat
from pathlib import Path

import numpy as np
import pytest

import auv_core.files as files
from auv_core.files import csv_text, npz_bytes, write_atomic

ROOT = Path(__file__).resolve().parents[1]
#: Hand-written temp-and-rename writers still to be routed through write_atomic (none left:
#: the mission files moved to auv_core/mission/ and use it).
PENDING: set[str] = set()


def test_text_and_bytes_arrive_whole_and_nothing_else_is_left(tmp_path: Path) -> None:
    text = "\u03c3 = 0.5\nline two\n"  # not ASCII: the UTF-8 bytes go to the file
    out = write_atomic(tmp_path / "a" / "doc.txt", text)  # the folder is made
    assert out == tmp_path / "a" / "doc.txt"
    assert out.read_bytes() == text.encode("utf-8")
    blob = bytes(range(256)) * 10
    write_atomic(out, blob)  # over the old file
    assert out.read_bytes() == blob
    assert [p.name for p in out.parent.iterdir()] == ["doc.txt"]


def test_a_failed_write_keeps_the_old_file_and_removes_the_temporary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "gains.toml"
    path.write_text("old\n")

    def disk_full(fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(files.os, "fsync", disk_full)
    with pytest.raises(OSError, match="No space"):
        write_atomic(path, "new\n")
    assert path.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["gains.toml"]


def test_the_content_is_synced_before_the_name_points_at_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[str] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd: int) -> None:
        calls.append("fsync")
        real_fsync(fd)

    def replace(src: str | Path, dst: str | Path) -> None:
        calls.append("replace")
        real_replace(src, dst)

    monkeypatch.setattr(files.os, "fsync", fsync)
    monkeypatch.setattr(files.os, "replace", replace)
    write_atomic(tmp_path / "x.json", "{}\n")
    assert calls == ["fsync", "replace"]


def test_the_mode_is_what_a_plain_write_gives(tmp_path: Path) -> None:
    umask = os.umask(0o022)
    try:
        new = write_atomic(tmp_path / "new.json", "{}")
        assert stat.S_IMODE(new.stat().st_mode) == 0o644  # 0o666 under the umask
        kept = tmp_path / "kept.json"
        kept.write_text("{}")
        kept.chmod(0o600)
        write_atomic(kept, "[]")
        assert stat.S_IMODE(kept.stat().st_mode) == 0o600  # the old file's
    finally:
        os.umask(umask)


def test_npz_and_csv_content_round_trip(tmp_path: Path) -> None:
    rows = np.array([[0.1, -2.5e-17, np.nan], [1.0 / 3.0, 7.0, -np.inf]])
    npz = write_atomic(tmp_path / "t.npz", npz_bytes({"a": rows, "b": rows[:, 0]}))
    with np.load(npz) as data:
        np.testing.assert_array_equal(data["a"], rows)
        np.testing.assert_array_equal(data["b"], rows[:, 0])
    csv = write_atomic(tmp_path / "t.csv", csv_text(rows, ("x", "y", "z")))
    assert csv.read_text().splitlines()[0] == "x,y,z"
    np.testing.assert_array_equal(np.loadtxt(csv, delimiter=",", skiprows=1), rows)  # %.17g


def _renames(path: Path) -> list[str]:
    """Calls in ``path`` that move a file into place, and ``.partial`` names it builds."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            owner = node.func.value
            if isinstance(owner, ast.Name) and (owner.id, node.func.attr) in {
                ("os", "replace"), ("os", "rename"), ("shutil", "move")
            }:  # fmt: skip
                found.append(f"line {node.lineno}: {owner.id}.{node.func.attr}")
        if (
            isinstance(node, ast.Constant)
            and isinstance(node.value, str)
            and node.value.endswith(".partial")
        ):
            found.append(f"line {node.lineno}: {node.value!r}")
    return found


def test_write_atomic_is_the_only_writer_that_renames_into_place() -> None:
    offenders = {}
    for package in ("auv_core", "vehicle_sim", "controller_service", "ground_tools"):
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if rel == "auv_core/files.py" or rel in PENDING:
                continue
            if found := _renames(path):
                offenders[rel] = found
    assert not offenders, offenders
    assert _renames(ROOT / "auv_core" / "files.py")  # the scanner sees the real one
    for rel in PENDING:  # an exemption that is no longer needed goes (a moved file has gone)
        path = ROOT / rel
        assert not path.exists() or _renames(path), f"{rel} renames no more: drop it from PENDING"
