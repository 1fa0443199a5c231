"""User pulses: CSV files, pulse sets, and the pulse specifications the commands accept.

A pulse CSV has a header ``time_s,accel_m_s2`` or ``time_s,accel_g`` and one sample per line
(blank lines and lines starting with ``#`` are skipped). Time is in seconds; the first sample is
taken as T0 (times are shifted so that it is 0). Acceleration is that of the struck car, positive
forward; ``accel_g`` is converted with g = 9.80665 m/s^2. Samples must be uniformly spaced: a
non-uniform file is resampled (linear interpolation) to the median step, or to ``rate_hz`` when
given, with a :class:`PulseResampledWarning`. Every bad input raises
:class:`seattune.errors.InputError` naming the file and line.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import logging
import math
import warnings
from pathlib import Path

import numpy as np

from seattune import _input
from seattune._io import write_csv
from seattune.errors import InputError
from seattune.pulses.library import (
    DEFAULT_RATE_HZ,
    G,
    KMH_PER_M_S,
    Pulse,
    check_rate,
    get_pulse,
    library_pulses,
)

log = logging.getLogger(__name__)

COLUMNS = {("time_s", "accel_m_s2"): 1.0, ("time_s", "accel_g"): G}
"""Accepted headers and the factor to m/s^2 of their acceleration column."""
MIN_SAMPLES = 10
MAX_ABS_G = 100.0
UNIFORM_TOLERANCE = 0.01
"""Largest deviation of a time step from the median step, as a fraction of it, still uniform."""


class PulseResampledWarning(UserWarning):
    """A pulse file was not uniformly sampled and has been resampled."""


def _rows(path: Path) -> tuple[list[str], int, list[tuple[int, list[str]]]]:
    """Header, its line number and the data rows (line number, fields) of a CSV file."""
    where = str(path)
    text = _input.read_text(path, "pulse CSV file")
    reader = csv.reader(io.StringIO(text, newline=""))
    header: list[str] | None = None
    header_line = 0
    rows: list[tuple[int, list[str]]] = []
    try:
        for fields in reader:
            if not any(f.strip() for f in fields) or fields[0].lstrip().startswith("#"):
                continue
            if header is None:
                header, header_line = [f.strip().lower() for f in fields], reader.line_num
            else:
                rows.append((reader.line_num, fields))
    except csv.Error as exc:
        raise InputError(f"{where}:{reader.line_num}", f"malformed CSV: {exc}") from None
    if header is None:
        raise InputError(where, "empty file; expected a header time_s,accel_m_s2 or time_s,accel_g")
    return header, header_line, rows


def _header_problem(header: list[str]) -> str:
    """What is wrong with a header that is not one of :data:`COLUMNS`: only what applies of
    missing, extra, repeated columns, both acceleration columns and the order."""
    known = ("time_s", "accel_m_s2", "accel_g")
    missing = [] if "time_s" in header else ["time_s"]
    if not {"accel_m_s2", "accel_g"} & set(header):
        missing.append("accel_m_s2 or accel_g")
    extra = [c for c in header if c not in known]
    repeated = sorted({c for c in header if header.count(c) > 1})
    parts = [f"missing column(s) {missing}"] if missing else []
    parts += [f"extra column(s) {extra}"] if extra else []
    parts += [f"repeated column(s) {repeated}"] if repeated else []
    if {"accel_m_s2", "accel_g"} <= set(header):
        parts.append("both accel_m_s2 and accel_g (one acceleration column only)")
    if not parts:
        parts.append("the columns are in the wrong order")
    return (
        f"header {','.join(header)!r}: {'; '.join(parts)}; "
        "expected exactly the two columns time_s,accel_m_s2 or time_s,accel_g, in this order"
    )


def _parse(path: Path) -> tuple[np.ndarray, np.ndarray, list[int], str]:
    """Times (s), accelerations (m/s^2), line numbers and the acceleration column's name."""
    where = str(path)
    header, header_line, rows = _rows(path)
    if tuple(header) not in COLUMNS:
        raise InputError(f"{where}:{header_line}", _header_problem(header))
    column = header[1]
    times, accels, lines = [], [], []
    for line, fields in rows:
        if len(fields) != 2:
            raise InputError(
                f"{where}:{line}", f"{len(fields)} values {fields!r}; expected 2 (time_s, {column})"
            )
        values = []
        for name, text in zip(header, fields):
            try:
                v = float(text.strip())
            except ValueError:
                raise InputError(f"{where}:{line}", f"{name} value {text!r} is not a number") from None
            if not math.isfinite(v):
                raise InputError(f"{where}:{line}", f"{name} value {text!r} is not finite; expected a finite number")
            values.append(v)
        times.append(values[0])
        accels.append(values[1])
        lines.append(line)
    if len(times) < MIN_SAMPLES:
        raise InputError(where, f"only {len(times)} samples; expected at least {MIN_SAMPLES}")
    t = np.array(times)
    a = np.array(accels) * COLUMNS[tuple(header)]
    bad = np.flatnonzero(np.diff(t) <= 0) + 1
    if bad.size:
        i = int(bad[0])
        raise InputError(
            f"{where}:{lines[i]}",
            f"time {times[i]!r} s is not after {times[i - 1]!r} s (line {lines[i - 1]}); "
            "time must increase strictly",
        )
    bad = np.flatnonzero(np.abs(a) > MAX_ABS_G * G)
    if bad.size:
        i = int(bad[0])
        raise InputError(
            f"{where}:{lines[i]}",
            f"{column} value {accels[i]!r} is {a[i] / G:.1f} g; expected |a| <= {MAX_ABS_G:g} g "
            "(check the unit: use the accel_g column for g)",
        )
    return t, a, lines, column


def _nice_rate(rate: float) -> float:
    return float(round(rate)) if abs(rate - round(rate)) <= 1e-6 * rate else rate


def read_pulse_csv(path: str | Path, rate_hz: float | None = None, name: str | None = None) -> Pulse:
    """Read a user pulse from CSV (see the module docstring for the format).

    path: the CSV file.
    rate_hz: resample to this rate (Hz, linear interpolation); default: keep the file's rate.
    name: the pulse name; default: the file name without suffix.
    """
    path = Path(path)
    where = str(path)
    t, a, _, _ = _parse(path)
    if t[0] != 0.0:
        log.info("%s: first sample at t = %g s taken as T0 (times shifted)", where, t[0])
        t = t - t[0]
    steps = np.diff(t)
    median = float(np.median(steps))
    uniform = float(np.max(np.abs(steps - median))) <= UNIFORM_TOLERANCE * median
    file_rate = _nice_rate((t.size - 1) / t[-1] if uniform else 1.0 / median)
    rate = check_rate(file_rate if rate_hz is None else rate_hz, f"{where}: sample rate")
    if not uniform:
        warnings.warn(
            f"{where}: non-uniform sampling (steps {steps.min():.6g} to {steps.max():.6g} s); "
            f"resampled to a uniform {rate:g} Hz by linear interpolation",
            PulseResampledWarning,
            stacklevel=2,
        )
    if not uniform or abs(rate - file_rate) > 1e-9 * rate:
        if uniform:
            log.info("%s: resampled from %g Hz to %g Hz", where, file_rate, rate)
        grid = np.arange(int(math.floor(t[-1] * rate + 1e-9)) + 1) / rate
        a, t = np.interp(grid, t, a), grid
    else:
        t = np.arange(t.size) / rate
    pulse = Pulse(None, name or path.stem, "user", rate, t, a, where)
    dv = pulse.delta_v_m_s()
    if not dv > 0:
        raise InputError(
            where,
            f"delta-V is {dv * KMH_PER_M_S:.3g} km/h; expected a positive delta-V "
            "(the struck car's forward acceleration is positive)",
        )
    return pulse


def write_pulse_csv(path: str | Path, pulse: Pulse) -> None:
    """Write ``pulse`` to ``path`` (atomically) with header ``time_s,accel_m_s2``, full precision."""
    write_csv(path, ["time_s", "accel_m_s2"], zip(pulse.time_s.tolist(), pulse.accel_m_s2.tolist()))


_SET_KEYS = {"name", "file", "label"}


def _read_set_toml(path: Path, rate_hz: float | None) -> list[Pulse]:
    where = str(path)
    doc = _input.load_toml(path, "pulse set file")
    entries = doc.get("pulse")
    if set(doc) - {"pulse"} or not isinstance(entries, list) or not entries:
        raise InputError(
            where,
            f"expected only [[pulse]] tables (with name = \"SN16\" or file = \"x.csv\"); "
            f"found keys {sorted(doc)}",
        )
    pulses = []
    for i, e in enumerate(entries):
        at = f"{where}: pulse[{i}]"
        if not isinstance(e, dict) or set(e) - _SET_KEYS or ("name" in e) == ("file" in e):
            raise InputError(
                at, f"{e!r}: expected exactly one of name = \"SN16\" or file = \"path.csv\", and an optional label"
            )
        label = e.get("label")
        if label is not None and (not isinstance(label, str) or not label.strip()):
            raise InputError(f"{at}.label", f"{label!r} is not a label; expected a non-empty string")
        if "name" in e:
            if not isinstance(e["name"], (str, int)) or isinstance(e["name"], bool):
                raise InputError(f"{at}.name", f"{e['name']!r} is not a pulse name or number")
            try:
                p = get_pulse(e["name"], DEFAULT_RATE_HZ if rate_hz is None else rate_hz)
            except InputError as exc:
                raise InputError(f"{at}.name", exc.problem) from None
        else:
            if not isinstance(e["file"], str):
                raise InputError(f"{at}.file", f"{e['file']!r} is not a path")
            file = path.parent / e["file"]
            if file.is_dir():
                raise InputError(f"{at}.file", f"{e['file']!r} is a folder ({file}); expected a pulse CSV file "
                                               "(a folder of pulses is a set of its own: give it as --pulses)")
            if not file.exists():
                raise InputError(f"{at}.file", f"{e['file']!r} not found (looked for {file})")
            p = read_pulse_csv(file, rate_hz)
        pulses.append(dataclasses.replace(p, name=label.strip()) if label else p)
    return pulses


def _unique(pulses: list[Pulse], where: str) -> list[Pulse]:
    seen: set[str] = set()
    for p in pulses:
        if p.name.upper() in seen:
            raise InputError(where, f"pulse name {p.name!r} appears twice; names in a set must be unique")
        seen.add(p.name.upper())
    return pulses


def read_pulse_set(path: str | Path, rate_hz: float | None = None) -> list[Pulse]:
    """Read a pulse set: a folder of pulse CSVs (sorted by file name) or a TOML set file.

    A TOML set lists ``[[pulse]]`` entries, each ``name = "SN16"`` (a library pulse) or
    ``file = "relative/path.csv"`` (relative to the TOML file), with an optional ``label`` that
    renames the pulse. ``rate_hz`` resamples every pulse (library pulses default to 10 kHz).
    """
    path = Path(path)
    if path.is_dir():
        files = sorted((f for f in path.iterdir() if f.is_file() and f.suffix.lower() == ".csv"),
                       key=lambda f: f.name)
        if not files:
            raise InputError(str(path), "no .csv pulse files in this folder")
        pulses = [read_pulse_csv(f, rate_hz) for f in files]
    elif path.is_file():
        pulses = _read_set_toml(path, rate_hz)
    else:
        raise InputError(str(path), "pulse set not found; expected a folder of CSV files or a TOML file")
    return _unique(pulses, str(path))


def resolve_pulses(spec: str, rate_hz: float | None = None) -> list[Pulse]:
    """The pulses named by ``spec``, as the commands accept them.

    ``spec`` is ``"all"`` (the 23 library pulses), a comma-separated list of library names or
    numbers (``"SN16,TR24"`` or ``"10,12"``), a pulse CSV file, a folder of CSV files or a TOML
    pulse set. ``rate_hz``: sample rate for library pulses (default 10 kHz) and resampling rate
    for files (default: their own rate).
    """
    text = str(spec).strip()
    if not text:
        raise InputError("pulses", "empty pulse specification; expected all, names, a CSV, a folder or a TOML set")
    path = Path(text)
    if text.lower() == "all":
        return library_pulses(DEFAULT_RATE_HZ if rate_hz is None else rate_hz)
    if path.is_dir() or (path.is_file() and path.suffix.lower() == ".toml"):
        return read_pulse_set(path, rate_hz)
    if path.exists():  # a file, or a device or FIFO the reader refuses by name
        return [read_pulse_csv(path, rate_hz)]
    if path.suffix.lower() in (".csv", ".toml") or "/" in text or "\\" in text:
        raise InputError(text, "pulse file or folder not found")
    rate = DEFAULT_RATE_HZ if rate_hz is None else rate_hz
    names = [n.strip() for n in text.split(",")]
    if not all(names):
        raise InputError(f"pulses {text!r}", "empty name in the comma-separated list")
    return _unique([get_pulse(n, rate) for n in names], f"pulses {text!r}")
