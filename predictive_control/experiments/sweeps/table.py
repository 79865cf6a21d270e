"""The resumable CSV table of a sweep: one line per finished run, durable once written.

Rows are appended as runs finish (one line, flushed and fsynced). A restarted sweep reads
the table and skips every key already in it, so an interrupted sweep resumes without
recomputing or losing a finished run.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ...errors import SettingsError


class ResultTable:
    """A CSV table of finished runs: one line per run, durable once :meth:`append` returns.

    Opening it for writing (``with table:``) locks the file against a second sweep and
    drops a last line cut short by a crash. Columns are those of the first row; a row with
    new columns rewrites the table atomically with the wider header.

    Args:
        path: The CSV file (created on the first append).
    """

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)
        self.columns: list[str] = []
        self._rows: dict[str, dict[str, Any]] = {}
        self._file: io.TextIOWrapper | None = None
        self._good_bytes = 0
        self._load()

    def _load(self) -> None:
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        self._good_bytes = data.rfind(b"\n") + 1  # a line torn by a crash is dropped
        reader = csv.DictReader(io.StringIO(data[: self._good_bytes].decode()))
        self.columns = list(reader.fieldnames or [])
        if self.columns and "key" not in self.columns:
            raise SettingsError("table", str(self.path), "has no 'key' column: not a sweep table")
        for record in reader:
            if None in record or None in record.values():
                continue
            row = {k: _parse_cell(v) for k, v in record.items()}
            self._rows.setdefault(str(row["key"]), row)

    def __contains__(self, key: str) -> bool:
        return key in self._rows

    def __len__(self) -> int:
        return len(self._rows)

    def get(self, key: str) -> dict[str, Any] | None:
        """The row of a key, or None."""
        return self._rows.get(key)

    def rows(self) -> list[dict[str, Any]]:
        """All rows in file order (numbers parsed, empty cells None)."""
        return list(self._rows.values())

    def __enter__(self) -> ResultTable:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "a+", newline="", encoding="utf-8")
        _lock(self._file, self.path)
        self._file.truncate(self._good_bytes)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def append(self, row: Mapping[str, Any]) -> None:
        """Write one row (header first if the table is new), flush and fsync it."""
        if self._file is None:
            raise SettingsError("table", str(self.path), "open it with 'with table:' first")
        new = [k for k in row if k not in self.columns]
        if new and self._rows:
            self._rewrite(self.columns + new)
        elif new:
            self.columns += new
            self._write_line(self.columns)
        self._write_line([_format_cell(row.get(k)) for k in self.columns])
        self._rows[str(row["key"])] = {
            k: _parse_cell(_format_cell(row.get(k))) for k in self.columns
        }

    def _write_line(self, cells: Sequence[str]) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(cells)
        self._file.write(buf.getvalue())
        self._file.flush()
        os.fsync(self._file.fileno())

    def _rewrite(self, columns: list[str]) -> None:
        from ...sim.result import atomic_write

        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(columns)
        for r in self._rows.values():
            writer.writerow([_format_cell(r.get(k)) for k in columns])
        text = buf.getvalue().encode()
        atomic_write(self.path, lambda f: f.write(text))
        self._file.close()
        self._file = open(self.path, "a", newline="", encoding="utf-8")
        _lock(self._file, self.path)
        self.columns = columns


def _lock(file: io.TextIOWrapper, path: Path) -> None:
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return
    try:
        fcntl.flock(file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        file.close()
        raise SettingsError(
            "table", str(path), "another sweep is writing it; wait for it or use another table"
        ) from None


def _format_cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return " ".join(str(value).splitlines())


def _parse_cell(text: str) -> Any:
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text
