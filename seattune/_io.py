"""Atomic file writes: a crash never leaves a half-written file behind.

Each writer writes to a temporary file in the destination's folder, flushes and fsyncs it, then
renames it over the destination (``os.replace`` is atomic on POSIX and Windows) and fsyncs the
folder, so the rename itself survives a power cut. The file gets the mode a plain ``open`` would
give it (0666 less the umask), not ``mkstemp``'s private 0600.

Output paths (:func:`output_target`): a path that exists and is not a regular file (a folder, a
device such as ``/dev/null``, a FIFO, a socket) is refused before anything is written: renaming
over it would replace the device or pipe with a plain file. A symbolic link is written through,
as a plain ``open`` would: its target is replaced atomically (the temporary file lies in the
target's folder) and the link stays; a link to something other than a regular file is refused
like that thing. A folder that is a link to a folder is an ordinary folder.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import stat
import tempfile
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

from seattune._input import file_kind
from seattune.errors import InputError


def output_target(path: str | os.PathLike) -> Path:
    """The file an output to ``path`` replaces: ``path`` itself, or the file a symbolic link
    ``path`` points to (a dangling link: the file it names). An InputError naming ``path`` where
    that exists and is not a regular file (a folder, a device, a FIFO, a socket)."""
    path = Path(path)
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        return target
    except OSError as exc:
        raise InputError(str(path), f"cannot write the output: {exc.strerror}") from None
    if not stat.S_ISREG(mode):
        via = f" (the link's target {target})" if target != path else ""
        raise InputError(str(path), f"is {file_kind(mode)}{via}; expected a regular file or a new path to "
                                    "write the output to")
    return target


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w", **kwargs: Any) -> Iterator[io.IOBase]:
    """Open a temporary file beside ``path``; on success rename it to ``path``, else delete it.
    ``path`` is refused or followed as :func:`output_target` says, before anything is written."""
    path = Path(path)
    if not path.is_symlink():
        path.parent.mkdir(parents=True, exist_ok=True)
    path = output_target(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    """The process umask (reading it means setting it: restored at once)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def fsync_dir(folder: str | os.PathLike) -> None:
    """Flush a folder's entries (a rename or a new file in it) to disk; a no-op where folders
    cannot be opened (Windows)."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems do not fsync folders
    finally:
        os.close(fd)


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    with atomic_open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(text)


def json_safe(obj: Any) -> Any:
    """``obj`` with non-finite floats as None (JSON null: e.g. HrCt = inf, no head-restraint
    contact in the record), so the file is standard JSON."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Write ``obj`` as indented JSON to ``path`` atomically (non-finite numbers as null)."""
    write_text(path, json.dumps(json_safe(obj), indent=2, sort_keys=False, allow_nan=False) + "\n")


def write_csv(path: str | os.PathLike, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> None:
    """Write a CSV with ``header`` and ``rows`` to ``path`` atomically."""
    with atomic_open(path, "w", encoding="utf-8", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        writer.writerows(rows)


def save_figure(fig: Any, path: str | os.PathLike, **kwargs: Any) -> None:
    """Save a matplotlib figure to ``path`` atomically; the format follows the file suffix."""
    path = Path(path)
    fmt = path.suffix.lstrip(".") or "png"
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format=fmt, **kwargs)
