"""The result files, written so that concurrent runs and kills cannot corrupt them: one lock for the CSVs, and
every file (CSV, model, page) written to a temporary name and renamed."""

from __future__ import annotations

import contextlib
import csv
import fcntl
import io
import os
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from .cells import ROW_KEY, Settings


@contextlib.contextmanager
def results_lock(settings: Settings) -> Iterator[None]:
    """One writer at a time (two --jobs processes, or two invocations) for the CSVs."""
    settings.logs_dir.mkdir(parents=True, exist_ok=True)
    with open(settings.logs_dir / ".results.lock", "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        yield


def atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)  # only left when something failed before the rename


def read_csv(path: Path) -> list[dict[str, str]]:
    if not path.is_file():
        return []
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def replace_rows(path: Path, columns: Sequence[str], rows: list[dict[str, Any]], key: Callable[[dict], tuple]) -> None:
    """Write ``rows`` into the CSV at ``path``, dropping existing rows with the same key, via a temporary file
    and a rename (a kill leaves the old file or the new one, never a partial row). Call under results_lock."""
    new_keys = {key({c: str(v) for c, v in row.items()}) for row in rows}
    kept = [row for row in read_csv(path) if key(row) not in new_keys]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(columns), lineterminator="\n")
    writer.writeheader()
    writer.writerows(kept)
    writer.writerows(rows)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, buffer.getvalue().encode())


def save_model_atomic(model: Any, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as handle:  # SB3 writes in place; a file object keeps the temporary name as is
            model.save(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None:  # none of the shipped files normalises; a retuned one would need the stats
        stats = path.with_name(f".{path.stem}.vecnormalize.pkl.tmp-{os.getpid()}")
        vec_normalize.save(str(stats))
        os.replace(stats, path.with_name(f"{path.stem}.vecnormalize.pkl"))


def table_key(row: dict[str, str]) -> tuple[str, ...]:
    return tuple(row[c] for c in ROW_KEY)


def curve_key(row: dict[str, str]) -> tuple[str, str, str]:
    return (row["method"], row["horizon"], row["seed"])


def clean_stale_tmp(directory: Path, name: str) -> None:
    for tmp in directory.glob(f".{name}*.tmp-*"):
        with contextlib.suppress(OSError):
            tmp.unlink()


def finished_keys(settings: Settings) -> set[tuple[str, ...]]:
    """The keys of the rows the table's CSV holds (a cell is done when all its keys are among them)."""
    return {table_key(r) for r in read_csv(settings.table_csv)}
