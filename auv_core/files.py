"""Writing a file so that a reader, or a crash, sees the old content or the new one, whole.

The one way this project writes what a user keeps whole (results, stores, saved gains, an .npz
log): every writer builds its content in memory and hands it to :func:`write_atomic`. The
logs that grow for as long as a run lasts are streamed instead (auv_core/tablelog.py).
"""

from __future__ import annotations

import contextlib
import io
import os
import secrets
import stat
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np


def write_atomic(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8, or bytes as they are) to a temporary file beside
    ``path``, fsync it, and rename it over ``path``; return ``path``.

    The rename is atomic on POSIX filesystems; the fsync makes the content durable before the
    name points at it, so a power cut leaves the old file rather than an empty one. On any
    failure the temporary file is removed and ``path`` is as it was. The file gets the mode a
    plain write would give it: the old file's, or a new file's under the umask.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.partial")
    # 0o666 and O_EXCL, as open() makes a new file: the umask applies, nothing is overwritten.
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as fh:
            with contextlib.suppress(FileNotFoundError):  # a new file keeps the umask's mode
                os.chmod(fh.fileno(), stat.S_IMODE(path.stat().st_mode))
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def npz_bytes(arrays: Mapping[str, Any]) -> bytes:
    """Named arrays as the bytes of an (uncompressed) NPZ file, for :func:`write_atomic`."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def csv_text(rows: Any, header: Sequence[str]) -> str:
    """Rows (n, len(header)) as CSV with a header line, every float to round trip (%.17g)."""
    return ",".join(header) + "\n" + csv_rows(rows)


def csv_rows(rows: Any) -> str:
    """Rows (n, width) as CSV lines, no header: what a streamed CSV log appends per batch."""
    buf = io.StringIO()
    np.savetxt(buf, rows, delimiter=",", fmt="%.17g")
    return buf.getvalue()
