"""Time-series schema: the one input format of the criteria, whatever produced the data.

A time series is a set of named channels sampled on one uniform time axis, SI units, one column
per channel in a CSV file, time 0 = T0, the onset of the impact. The model's simulation, a sled
test or another simulator can all write it; :func:`seattune.criteria.compute_criteria` reads
nothing else. The channels are listed in :data:`CHANNELS` (see ``docs/criteria.md``).

Axes and signs: x points forward in the car (and, for the neck loads, anterior in the local
neck frame); loads on the head and neck follow the SAE J211 rule for neck load cells: the load
that the part below the cut applies to the part above it. Displacements of the seat are positive
rearward (the direction the seat gives way in a rear impact).

Columns not in :data:`CHANNELS` are allowed and kept as they are (any finite floats).
"""

from __future__ import annotations

import csv
import io
import math
import os
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Iterator, Mapping

import numpy as np

from seattune import _input
from seattune._io import write_csv
from seattune.errors import InputError

#: Relative tolerance on the sample spacing: every step must be within this fraction of dt.
UNIFORM_RTOL = 1e-3


@dataclass(frozen=True)
class Channel:
    """One channel of the schema.

    name: the CSV column name (unit in the name's suffix).
    unit: SI unit.
    description: what the channel is.
    sign: the sign convention.
    required: whether every time series must carry it.
    """

    name: str
    unit: str
    description: str
    sign: str
    required: bool


CHANNELS: tuple[Channel, ...] = (
    Channel("time_s", "s", "time; 0 = T0, onset of the impact (sled/car-floor motion)",
            "increasing, uniform steps; may start before 0 (pre-trigger data)", True),
    Channel("sled_ax_m_s2", "m/s^2", "x-acceleration of the sled / car floor (the pulse)",
            "forward positive", False),
    Channel("head_ax_m_s2", "m/s^2", "x-acceleration of the head centre of gravity",
            "forward positive", True),
    Channel("t1_ax_m_s2", "m/s^2", "x-acceleration of the first thoracic vertebra (T1)",
            "forward positive", True),
    Channel("head_vx_rel_m_s", "m/s", "x-velocity of the head centre of gravity relative to the sled",
            "forward positive", True),
    Channel("hr_force_n", "N", "head-restraint contact force (magnitude)",
            "contact while > threshold (default 1 N); >= 0", True),
    Channel("upper_neck_fx_n", "N", "upper-neck shear force on the head at the occipital condyle",
            "positive when the force on the head points forward (anterior)", True),
    Channel("upper_neck_fz_n", "N", "upper-neck axial force on the head at the occipital condyle",
            "tension positive", True),
    Channel("upper_neck_my_nm", "N*m", "upper-neck moment on the head at the occipital condyle",
            "flexion positive (chin towards chest)", True),
    Channel("lower_neck_fx_n", "N", "lower-neck shear force at C7/T1 (on the neck, from T1)",
            "positive when the force on the neck points forward (anterior)", True),
    Channel("lower_neck_my_nm", "N*m", "lower-neck moment at C7/T1 (on the neck, from T1)",
            "flexion positive", True),
    Channel("theta_oc_c1_deg", "deg", "intervertebral rotation OC/C1 (head relative to C1)",
            "flexion positive", False),
    Channel("theta_c7_t1_deg", "deg", "intervertebral rotation C7/T1 (C7 relative to T1)",
            "extension positive (so NDI = OC/C1 + C7/T1 is positive in retraction)", False),
    Channel("seatpan_x_m", "m", "seat-pan displacement relative to the car floor",
            "rearward positive", False),
    Channel("seatback_top_x_m", "m",
            "horizontal displacement of the seatback's upper edge relative to the car floor",
            "rearward positive", False),
    Channel("seatback_rot_deg", "deg", "seatback rotation from its initial angle",
            "rearward positive", False),
)

#: Largest magnitude a schema channel of each unit can have in a sled test or its simulation;
#: beyond it a value is a sensor, unit or file fault, refused by the readers of files
#: (:func:`check_physical`). Generous: a head striking a rigid surface peaks at a few hundred g,
#: neck loads stay below a few kN and N*m, seat travel below a metre.
PHYSICAL_BOUNDS: Mapping[str, tuple[float, str]] = MappingProxyType({
    "m/s^2": (1000 * 9.80665, "1000 g"), "m/s": (100.0, "360 km/h"), "N": (1e5, "100 kN"),
    "N*m": (1e4, "10 kN*m"), "deg": (360.0, "a full turn"), "m": (10.0, "10 m"),
})

CHANNEL_BY_NAME: Mapping[str, Channel] = MappingProxyType({c.name: c for c in CHANNELS})
REQUIRED_CHANNELS: tuple[str, ...] = tuple(c.name for c in CHANNELS if c.required)


class TimeSeries(Mapping[str, np.ndarray]):
    """An immutable mapping channel name -> 1-D float array on one uniform time axis.

    Validated on construction: every required channel of :data:`CHANNELS` present; all arrays
    1-D, the same length (at least 3 samples) and finite; ``time_s`` strictly increasing with
    uniform steps (each within ``UNIFORM_RTOL`` of ``dt``) and T0 = 0 inside the record
    (first sample at or before half a step after 0, last sample after 0).

    ``source`` names where the data came from; it prefixes the error messages.
    """

    def __init__(self, channels: Mapping[str, object], *, source: str = "time series"):
        self._source = str(source)
        data: dict[str, np.ndarray] = {}
        for name, values in channels.items():
            where = f"{self._source}: channel {name!r}"
            try:
                arr = np.array(values, dtype=float)
            except (TypeError, ValueError) as exc:
                raise InputError(where, f"values are not numbers ({exc})") from None
            if arr.ndim != 1:
                raise InputError(where, f"expected a 1-D array, got shape {arr.shape}")
            arr.setflags(write=False)
            data[str(name)] = arr
        missing = [n for n in REQUIRED_CHANNELS if n not in data]
        if missing:
            raise InputError(self._source, f"missing required channel(s) {', '.join(missing)}; "
                                           f"required: {', '.join(REQUIRED_CHANNELS)}")
        n = data["time_s"].size
        for name, arr in data.items():
            where = f"{self._source}: channel {name!r}"
            if arr.size != n:
                raise InputError(where, f"{arr.size} samples, expected {n} (the length of time_s)")
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise InputError(where, f"sample {bad[0]} is {float(arr[bad[0]])!r}, "
                                        "expected a finite number")
        if n < 3:
            raise InputError(f"{self._source}: channel 'time_s'", f"{n} samples, expected at least 3")
        _check_time(data["time_s"], f"{self._source}: channel 'time_s'",
                    lambda i: f"{self._source}: channel 'time_s', sample {i}")
        self._data = MappingProxyType(data)
        t = data["time_s"]
        self._dt = float((t[-1] - t[0]) / (n - 1))

    def __getitem__(self, key: str) -> np.ndarray:
        return self._data[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    @property
    def dt(self) -> float:
        """Sample period in seconds (mean step of ``time_s``)."""
        return self._dt

    @property
    def time(self) -> np.ndarray:
        """The time axis ``time_s`` in seconds (T0 = 0)."""
        return self._data["time_s"]

    @property
    def source(self) -> str:
        """Where the data came from (a file name or a label)."""
        return self._source

    @property
    def extra_channels(self) -> tuple[str, ...]:
        """Channels not in the schema, in their original order."""
        return tuple(n for n in self._data if n not in CHANNEL_BY_NAME)

    def __repr__(self) -> str:
        return (f"TimeSeries({self._source!r}, {self.time.size} samples, dt={self._dt:g} s, "
                f"channels={list(self._data)})")


def _check_time(t: np.ndarray, where: str, where_sample) -> None:
    """Strictly increasing, uniform, containing T0; ``where_sample(i)`` locates sample i."""
    steps = np.diff(t)
    nonpos = np.flatnonzero(steps <= 0)
    if nonpos.size:
        i = int(nonpos[0]) + 1
        raise InputError(where_sample(i), f"time {float(t[i])!r} s after {float(t[i - 1])!r} s: "
                                          "expected strictly increasing time")
    dt = float((t[-1] - t[0]) / (t.size - 1))
    off = np.flatnonzero(np.abs(steps - dt) > UNIFORM_RTOL * dt)
    if off.size:
        # one odd step shifts the mean step, so that every step is off it: name the first step
        # off the median step (the regular one), the sample that is actually out of place
        median = float(np.median(steps))
        odd = np.flatnonzero(np.abs(steps - median) > UNIFORM_RTOL * median)
        i = int((odd if odd.size else off)[0]) + 1
        ref = median if odd.size else dt
        raise InputError(where_sample(i),
                         f"step {float(steps[i - 1])!r} s from {float(t[i - 1])!r} s to {float(t[i])!r} s: "
                         f"expected a uniform step of {ref!r} s (within {UNIFORM_RTOL:.0e} relative)")
    if t[0] > 0.5 * dt or t[-1] <= 0:
        raise InputError(where, f"record spans {float(t[0])!r} s to {float(t[-1])!r} s: expected "
                                "T0 = 0 s inside the record (time 0 is the onset of the impact)")


def check_physical(channels: Mapping[str, np.ndarray], where_sample) -> None:
    """Every schema channel (not ``time_s``, not the extra channels) within its unit's
    :data:`PHYSICAL_BOUNDS`; ``where_sample(name, i)`` locates sample i of channel ``name``."""
    for name, values in channels.items():
        channel = CHANNEL_BY_NAME.get(name)
        if channel is None or channel.unit not in PHYSICAL_BOUNDS:
            continue
        bound, words = PHYSICAL_BOUNDS[channel.unit]
        bad = np.flatnonzero(np.abs(np.asarray(values, dtype=float)) > bound)
        if bad.size:
            i = int(bad[0])
            raise InputError(where_sample(name, i),
                             f"{float(values[i])!r} {channel.unit} is beyond any physical {name} (|value| <= "
                             f"{bound:g} {channel.unit}, {words}); expected a measured or simulated value "
                             "(check the unit and the sensor)")


def read_timeseries_csv(path: str | os.PathLike) -> TimeSeries:
    """Read a time-series CSV (header row of channel names, one row per sample).

    Lines starting with ``#`` and blank lines are skipped (use them for notes). Every cell must
    be a finite number. Errors name the file, the line and the column.
    """
    path = Path(path)
    text = _input.read_text(path, "time-series CSV file")
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        rows = [(reader.line_num, row) for row in reader
                if row and any(c.strip() for c in row) and not row[0].lstrip().startswith("#")]
    except csv.Error as exc:
        raise InputError(f"{path}:{reader.line_num}", f"malformed CSV: {exc}") from None
    if not rows:
        raise InputError(str(path), "empty file: expected a header row of channel names")
    header_line, header = rows[0]
    header = [h.strip() for h in header]
    seen: dict[str, int] = {}
    for col, name in enumerate(header, start=1):
        if not name:
            raise InputError(f"{path}:{header_line}", f"column {col} has an empty name")
        if name in seen:
            raise InputError(f"{path}:{header_line}",
                             f"column {col} {name!r} repeats column {seen[name]}")
        seen[name] = col
    missing = [n for n in REQUIRED_CHANNELS if n not in seen]
    if missing:
        raise InputError(f"{path}:{header_line}",
                         f"missing required column(s) {', '.join(missing)}; "
                         f"required: {', '.join(REQUIRED_CHANNELS)}")
    body = rows[1:]
    values = np.empty((len(body), len(header)))
    for r, (lineno, row) in enumerate(body):
        if len(row) != len(header):
            raise InputError(f"{path}:{lineno}",
                             f"{len(row)} fields, expected {len(header)} (one per header column)")
        for c, cell in enumerate(row):
            where = f"{path}:{lineno}, column {header[c]!r}"
            try:
                v = float(cell)
            except ValueError:
                raise InputError(where, f"{cell!r} is not a number") from None
            if math.isnan(v):
                raise InputError(where, f"{cell!r} is NaN: expected a finite number")
            if math.isinf(v):
                raise InputError(where, f"{cell!r} is infinite: expected a finite number")
            values[r, c] = v
    if len(body) < 3:
        raise InputError(str(path), f"{len(body)} data rows, expected at least 3")
    lines = [lineno for lineno, _ in body]
    t = values[:, header.index("time_s")]
    _check_time(t, f"{path}: column 'time_s'", lambda i: f"{path}:{lines[i]}, column 'time_s'")
    check_physical({name: values[:, c] for c, name in enumerate(header)},
                   lambda name, i: f"{path}:{lines[i]}, column {name!r}")
    return TimeSeries({name: values[:, c] for c, name in enumerate(header)}, source=str(path))


def write_timeseries_csv(path: str | os.PathLike, ts: Mapping[str, np.ndarray]) -> None:
    """Write ``ts`` as a time-series CSV (atomically; floats written exactly, round-trip safe).

    Columns: the schema channels present, in :data:`CHANNELS` order, then the extra channels
    in their own order.
    """
    if not isinstance(ts, TimeSeries):
        ts = TimeSeries(ts, source=str(path))
    names = [c.name for c in CHANNELS if c.name in ts] + list(ts.extra_channels)
    columns = [ts[n] for n in names]
    rows = (tuple(repr(float(col[i])) for col in columns) for i in range(ts.time.size))
    write_csv(path, names, rows)
