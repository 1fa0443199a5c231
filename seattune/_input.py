"""Bounded, checked reading of user input files: one place for every reader of the project.

Every reader of a file a user names (pulse CSV, time-series CSV, parameter TOML/JSON, study and
calibration TOML, fault set, protocol, Table A2 CSV, ISO-MME) gets its bytes from
:func:`read_bytes`, which refuses what is not a regular file (a folder, ``/dev/zero``, a FIFO,
a socket: reading one could block or fill the memory) and files above :data:`MAX_INPUT_BYTES`,
naming the file, its size and the limit. :func:`decode` turns the bytes into text with an error
that says where the first byte that is not UTF-8 is; :func:`parse_toml` and :func:`parse_json`
parse with errors for nesting deeper than :data:`MAX_NESTING` and (JSON) duplicate keys, which
the standard parsers take silently (the last one wins). Every error is an
:class:`~seattune.errors.InputError` (one line, exit status 2 on the command line).
"""

from __future__ import annotations

import json
import os
import stat
import tomllib
from pathlib import Path
from typing import Any

from seattune.errors import InputError

MAX_INPUT_BYTES = 200_000_000
"""Largest input file read (200 MB): a 10 kHz, 20-channel time series of 10 s is about 4 MB."""

MAX_NESTING = 32
"""Deepest nesting of tables and arrays accepted in a TOML or JSON input (the project's own
files nest 3 deep); deeper input is refused before the parser's or a reader's recursion fails."""


def file_kind(mode: int) -> str:
    """What a file of this ``st_mode`` is, in words."""
    for test, name in ((stat.S_ISDIR, "a folder"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISREG, "a regular file")):
        if test(mode):
            return name
    return "not a regular file"


def read_bytes(path: str | os.PathLike, what: str = "input file", limit: int | None = None) -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them (default
    :data:`MAX_INPUT_BYTES`); an InputError naming the file for a missing or unreadable file,
    anything that is not a regular file, or a larger one."""
    where = str(path)
    limit = MAX_INPUT_BYTES if limit is None else limit
    try:
        st = os.stat(path)  # never open a FIFO or a device: opening or reading one can block forever
    except FileNotFoundError:
        raise InputError(where, f"cannot read the {what}: not found") from None
    except OSError as exc:
        raise InputError(where, f"cannot read the {what}: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise InputError(where, f"is {file_kind(st.st_mode)}; expected the {what} as a regular file")
    if st.st_size > limit:
        raise InputError(where, f"{st.st_size} bytes; expected a {what} of at most {limit} bytes "
                                f"({limit / 1e6:g} MB)")
    try:
        with open(path, "rb") as fh:
            data = fh.read(limit + 1)  # the file may have grown since the stat
    except OSError as exc:
        raise InputError(where, f"cannot read the {what}: {exc.strerror}") from None
    if len(data) > limit:
        raise InputError(where, f"more than {limit} bytes; expected a {what} of at most {limit} bytes "
                                f"({limit / 1e6:g} MB)")
    return data


def decode(data: bytes, where: str, what: str = "input file") -> str:
    """``data`` as UTF-8 text (a leading byte-order mark dropped); an InputError naming the
    first byte (and its line) that is not UTF-8."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise InputError(where, f"not a UTF-8 text file (not UTF-8 text at byte {exc.start}, line {line}: "
                                f"0x{data[exc.start]:02x}, {exc.reason}); expected the {what} saved as UTF-8") from None


def read_text(path: str | os.PathLike, what: str = "input file") -> str:
    """:func:`read_bytes` then :func:`decode`: a user's UTF-8 text file, bounded."""
    return decode(read_bytes(path, what), str(path), what)


def _deepest(data: Any) -> tuple[int, str]:
    """The nesting depth of ``data`` (dicts and lists; a scalar is 0) and the key path of its
    deepest point (iterative: a deep input never exhausts the stack)."""
    best, best_path = 0, ""
    stack = [(data, 0, "")]
    while stack:
        node, depth, at = stack.pop()
        if isinstance(node, dict):
            items = [(f"{at}.{k}" if at else str(k), v) for k, v in node.items()]
        elif isinstance(node, list):
            items = [(f"{at}[{i}]", v) for i, v in enumerate(node)]
        else:
            continue
        if depth + 1 > best:
            best, best_path = depth + 1, at
        if depth + 1 > MAX_NESTING:
            break
        stack.extend((v, depth + 1, p) for p, v in items)
    return best, best_path


def check_nesting(data: Any, where: str) -> Any:
    """``data`` unchanged; an InputError where tables and arrays nest deeper than :data:`MAX_NESTING`."""
    depth, at = _deepest(data)
    if depth > MAX_NESTING:
        short = at if len(at) <= 60 else at[:60] + "..."
        raise InputError(where, f"key {short or '(top level)'}: tables and arrays nested more than "
                                f"{MAX_NESTING} deep; expected at most {MAX_NESTING} levels")
    return data


def _too_deep(where: str) -> InputError:
    return InputError(where, f"tables and arrays nested too deep for the parser; expected at most "
                             f"{MAX_NESTING} levels")


def parse_toml(text: str, where: str) -> dict:
    """``text`` parsed as TOML, nesting checked; a TOML syntax error is left to the caller
    (``tomllib.TOMLDecodeError``), so each reader words it as before."""
    try:
        data = tomllib.loads(text)
    except RecursionError:
        raise _too_deep(where) from None
    return check_nesting(data, where)


def _unique_keys(where: str):
    def hook(pairs: list[tuple[str, Any]]) -> dict:
        out: dict = {}
        for key, value in pairs:
            if key in out:
                raise InputError(where, f"key {key!r} appears twice in one object (values {out[key]!r} and "
                                        f"{value!r}); expected each key once")
            out[key] = value
        return out
    return hook


def parse_json(text: str, where: str) -> Any:
    """``text`` parsed as JSON with each key once per object and nesting checked; a syntax error
    is left to the caller (``json.JSONDecodeError``)."""
    try:
        data = json.loads(text, object_pairs_hook=_unique_keys(where))
    except RecursionError:
        raise _too_deep(where) from None
    return check_nesting(data, where)


def load_toml(path: str | os.PathLike, what: str = "TOML file") -> dict:
    """A user's TOML file read (bounded), decoded and parsed; every error an InputError naming it."""
    where = str(path)
    text = read_text(Path(path), what)
    try:
        return parse_toml(text, where)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(where, f"not valid TOML: {exc}") from None
