"""A log of float64 rows under named columns, streamed to disk in batches as a run goes.

The truth log (``vehicle_sim/truthlog.py``) and the flight log
(``controller_service/flight_log.py``) are both one row per control period, for as long as a
run lasts: hours, in a soak or a deployment. Neither may hold its rows in memory, and a
SIGKILL must not take the run's data with it. :class:`TableLog` keeps one batch of rows and
writes it out when it spans :data:`BATCH_S` of the log's time column or of wall time,
whichever comes first, so a killed process loses at most the rows of its last half second.

The format follows the file name:

``.arrows`` or ``.arrow``
    An Arrow IPC *stream* (the stream format, not the file format): a schema, then one
    record batch per flush. The file format needs a footer written at close, so a file cut by
    SIGKILL could not be opened; a stream is read message by message and stays readable up to
    its last complete batch. Each batch goes out in one ``write``, so a killed process leaves
    whole batches only. pyarrow: ``pyarrow.ipc.open_stream(path).read_all()`` (then
    ``.to_pandas()``); polars: ``polars.read_ipc_stream(path)``.
``.csv``
    A header line, then the rows of each batch appended in one ``write`` (every float to
    round trip, %.17g): crash-safe in the same way, about three times the size.
``.npz``
    Named arrays, as before the logs were streamed. A zip of whole arrays cannot grow, so the
    rows stream to ``FILE.partial.arrows`` beside it and are converted when the log is closed
    (the whole table in memory once, at the end); a killed run leaves that partial stream,
    which :func:`read_columns` reads. Kept for the tools and users that expect it; long runs
    should log ``.arrows``.

Opening a log creates its file (an error then, not after the run, if the folder is missing or
not writable). :func:`read_columns` is the one reader of all three formats.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auv_core.files import csv_rows, npz_bytes, write_atomic
from auv_core.kinematics import FloatArray

#: The most a batch spans (s, of the time column and of wall time) before it is written.
BATCH_S = 0.5
#: ...and the most rows it holds (a 1000 Hz log reaches this before BATCH_S).
BATCH_ROWS = 1024

SUFFIXES = (".arrows", ".arrow", ".csv", ".npz")
ARROW_SUFFIXES = (".arrows", ".arrow")
PARTIAL_SUFFIX = ".partial.arrows"


class OutputPathError(ValueError):
    """An output file that cannot be written where it was asked for."""


def check_suffix(path: Path, what: str) -> None:
    """ValueError unless ``path`` names a format a :class:`TableLog` writes."""
    if path.suffix.lower() not in SUFFIXES:
        raise ValueError(f"{what} {path}: use a {', '.join(SUFFIXES[:-1])} or {SUFFIXES[-1]} "
                         "file name")  # fmt: skip


def check_output_path(path: Path, what: str) -> None:
    """OutputPathError, naming ``what`` (e.g. ``--stats-json``), unless a file can be made at
    ``path``: its folder exists, is a folder, and takes a new file (tried, not guessed)."""
    _check_folder(path, what)
    probe = path.parent / f".{path.name}.{os.getpid()}.probe"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except OSError as exc:
        raise OutputPathError(f"{what} {path}: cannot write in {path.parent}: "
                              f"{exc.strerror}") from None  # fmt: skip
    os.close(fd)
    probe.unlink()


def _check_folder(path: Path, what: str) -> None:
    folder = path.parent
    if not folder.exists():
        raise OutputPathError(f"{what} {path}: the folder {folder} does not exist")
    if not folder.is_dir():
        raise OutputPathError(f"{what} {path}: {folder} is not a folder")
    if path.is_dir():
        raise OutputPathError(f"{what} {path}: is a folder")


def _arrays_of_columns(columns: Sequence[str]) -> Callable[[FloatArray], dict[str, FloatArray]]:
    return lambda rows: {name: rows[:, i] for i, name in enumerate(columns)}


class TableLog:
    """Rows of ``len(columns)`` float64, appended one by one and written in batches.

    ``path`` None keeps no row at all and only counts them (:attr:`rows`): a run that asked
    for no log. ``prepare(block)`` completes a batch (n, width) in place just before it is
    written (the truth log computes its disturbance column there). ``npz_arrays(rows)`` names
    the arrays of an ``.npz`` log (default: one per column). ``time_index`` is the column a
    batch's span is measured in. Opening creates the file: OutputPathError (naming ``what``)
    if its folder is missing, not a folder, or does not take it.

    Rows are written by :meth:`append` (when the batch is due) and :meth:`close`; a process
    that stops appending (its peer gone) keeps its last batch, under BATCH_S of the time
    column, until it appends again or closes.
    """

    def __init__(
        self,
        path: Path | None,
        columns: Sequence[str],
        *,
        what: str = "log",
        prepare: Callable[[FloatArray], None] | None = None,
        npz_arrays: Callable[[FloatArray], Mapping[str, Any]] | None = None,
        time_index: int = 0,
    ) -> None:
        self.path, self.columns, self.what = path, tuple(columns), what
        self.rows = 0  #: rows appended so far (written or, with no path, only counted)
        self.failed: str | None = None  #: why the log stopped being written (a full disk)
        self._prepare, self._time = prepare, time_index
        self._npz_arrays = npz_arrays or _arrays_of_columns(self.columns)
        self._closed = False
        self._fd: int | None = None
        if path is None:
            return
        check_suffix(path, what)
        _check_folder(path, what)
        suffix = path.suffix.lower()
        self._format = "csv" if suffix == ".csv" else "arrow"
        self._file = path.with_name(path.name + PARTIAL_SUFFIX) if suffix == ".npz" else path
        self._buf = np.empty((BATCH_ROWS, len(self.columns)))
        self._n = 0
        self._wall0 = 0.0
        try:
            self._fd = os.open(self._file, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        except OSError as exc:
            raise OutputPathError(f"{what} {path}: cannot write it: {exc.strerror}") from None
        if self._format == "csv":
            self._write(self._fd, ",".join(self.columns).encode("ascii") + b"\n")
        else:
            import pyarrow as pa  # only when an Arrow log is asked for

            self._schema = pa.schema([(name, pa.float64()) for name in self.columns])
            self._write(self._fd, self._schema.serialize().to_pybytes())

    def append(self, row: FloatArray) -> None:
        """One row (width,); the batch is written once it spans BATCH_S or holds BATCH_ROWS."""
        if self._closed:
            raise ValueError(f"{self.what} {self.path}: appended to after it was closed")
        self.rows += 1
        if self._fd is None:
            return
        buf, n = self._buf, self._n
        buf[n] = row
        now = time.monotonic()
        if n == 0:
            self._wall0 = now
        self._n = n + 1
        if (
            self._n == BATCH_ROWS
            or buf[n, self._time] - buf[0, self._time] >= BATCH_S
            or now - self._wall0 >= BATCH_S
        ):
            self.flush()

    def flush(self) -> None:
        """Write the rows held, in one ``write``."""
        if self._fd is None or self._n == 0:
            return
        block = self._buf[: self._n]
        if self._prepare is not None:
            self._prepare(block)
        try:
            if self._format == "csv":
                self._write(self._fd, csv_rows(block).encode("ascii"))
            else:
                import pyarrow as pa

                cols = np.ascontiguousarray(block.T)  # pa.array of each row of it: no copy
                batch = pa.RecordBatch.from_arrays([pa.array(c) for c in cols],
                                                   schema=self._schema)  # fmt: skip
                # malloc's heap, which reuses the same few blocks batch after batch: Arrow's
                # default pool (mimalloc) holds on to pages, a step in the resident memory.
                self._write(self._fd, batch.serialize(memory_pool=pa.system_memory_pool()))
        except OSError as exc:  # a full disk must not stop the vehicle: the log stops instead
            self.failed = f"{self.what} {self.path}: stopped at row {self.rows}: {exc.strerror}"
            print(f"error: {self.failed}", file=sys.stderr, flush=True)
            os.close(self._fd)
            self._fd = None
        self._n = 0

    @staticmethod
    def _write(fd: int, data: Any) -> None:
        """``data`` (bytes, or an Arrow buffer) to ``fd``: one write() unless the kernel
        takes less, which a regular file does only when the disk is full."""
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view) :]

    def close(self) -> None:
        """Write what is held, end the stream, make it durable (fsync), and for ``.npz``
        convert the partial stream and remove it. Closing twice does nothing."""
        if self._closed:
            return
        self._closed = True
        if self._fd is None or self.path is None:
            return
        self.flush()
        if self._fd is None:  # the disk filled up: what was written stays readable
            return
        try:
            if self._format == "arrow":
                self._write(self._fd, b"\xff\xff\xff\xff\x00\x00\x00\x00")  # end of stream
            os.fsync(self._fd)
        except OSError as exc:
            self.failed = f"{self.what} {self.path}: not closed cleanly: {exc.strerror}"
            print(f"error: {self.failed}", file=sys.stderr, flush=True)
        os.close(self._fd)
        self._fd = None
        if self._file != self.path:
            table = _read_arrow(self._file)
            rows = np.column_stack([table[c] for c in self.columns]).reshape(-1, len(self.columns))
            write_atomic(self.path, npz_bytes(self._npz_arrays(rows)))
            self._file.unlink()


def read_columns(path: Path, columns: Sequence[str]) -> dict[str, FloatArray]:
    """The named columns of a log written by :class:`TableLog` (any of its formats), or of an
    ``.npz`` whose run was killed (its ``.partial.arrows``). An ``.npz`` must hold one array
    per column; a cut Arrow stream gives its complete batches."""
    suffix = path.suffix.lower()
    if suffix == ".npz" and not path.exists():
        partial = path.with_name(path.name + PARTIAL_SUFFIX)
        if partial.exists():
            path, suffix = partial, ".arrows"
    if suffix == ".npz":
        with np.load(path) as data:
            return {name: np.asarray(data[name]) for name in columns}
    if suffix == ".csv":
        rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2).reshape(-1, len(columns))
        return {name: rows[:, i] for i, name in enumerate(columns)}
    table = _read_arrow(path)
    missing = [c for c in columns if c not in table]
    if missing:
        raise ValueError(f"{path}: no column {', '.join(missing)} in the log")
    return {name: table[name] for name in columns}


def _read_arrow(path: Path) -> dict[str, FloatArray]:
    """Every column of an Arrow IPC stream, up to its last complete batch."""
    import pyarrow as pa

    with pa.OSFile(str(path)) as fh:
        try:
            reader = pa.ipc.open_stream(fh)
        except (OSError, pa.ArrowInvalid) as exc:
            raise ValueError(f"{path}: not an Arrow IPC stream ({exc})") from None
        batches = []
        while True:
            try:
                batches.append(reader.read_next_batch())
            except StopIteration:
                break
            except (OSError, pa.ArrowInvalid):
                break  # a batch cut short by a killed writer: the ones before it stand
        table = pa.Table.from_batches(batches, schema=reader.schema)
    # Writable arrays, as np.load gives (a single batch's would be read-only views).
    return {name: np.require(table.column(name).to_numpy(), requirements="W")
            for name in table.column_names}  # fmt: skip
