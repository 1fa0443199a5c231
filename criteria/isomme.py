"""Sled tests in ISO-MME (ISO/TS 13499): read a test into the time-series schema, and write one.

An ISO-MME test is a header file ``<test>.mme`` and a folder ``Channel/`` beside it holding one
file per channel (``<test>.001``, ``<test>.002``, ...). A channel file is a block of header
lines ``Key :value`` (``Channel code``, ``Name of the channel``, ``Unit``, ``Sampling interval``
in s, ``Time of first sample`` in s, ``Number of samples``), then one sample per line.

Channels are found by their 16-character ISO code (positions 1-2 test object and seat
position, 3-6 main location, 7-10 fine locations 1-2, 11-12 fine location 3 / dummy type,
13-14 physical dimension, 15 direction, 16 filter class); :data:`CODE_MAP` lists which code
gives which schema channel. Positions 1-2 and 16 are not matched: where several channels give
one schema channel, the unfiltered one (filter class ``0`` or ``P``) is taken, else the one with
the highest CFC (A = 1000, B = 600, C = 180, D = 60), since the criteria apply their own
filters. SAE J211 signs (x forward, neck loads on the head, tension and flexion positive) are
the schema's signs, so no channel is negated.

Only the channels used are read in full (the others' headers only), so a ``NOVALUE`` sample or
an odd unit in an unused channel does not matter; in a used channel it is an error naming the
channel and the sample. A channel's time axis is implicit (``Time of first sample``,
``Sampling interval``) or explicit (``Reference channel :explicit`` and ``Reference channel
name``: the code of a time channel, ISO main location ``TIRS`` or dimension ``TI``, in s).
T1: where the left and right T1 accelerometers are both recorded (BioRID, :data:`T1_SIDES`)
their mean is ``t1_ax_m_s2`` (Euro NCAP CP 005 NIC), else the one T1 channel found.
Seatback rotation (:data:`CODE_MAP` ``seatback_rot_deg``: main location ``SEBA`` "Seat Back",
dimension ``AN`` angle, direction ``Y``) is taken relative to its value at T0.

The BioRID upper-neck load cell sits below the occipital condyle; its moment is transferred to
the OC as ``My_OC = My_loadcell - Fx * d``, d = :data:`OC_LEVER_M` per dummy type (see
``docs/criteria.md``); the load-cell moment is kept as the extra channel
:data:`LOAD_CELL_MY`. This module reads the documented text format itself: the maintained
reader (pyisomme 1.1) pins numpy 1.26, scipy 1.12 and matplotlib 3.7, older than this
project's, and pulls in plotly, kaleido, astropy and python-pptx.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Mapping

import numpy as np

from seattune import _input, _io
from seattune.criteria.schema import REQUIRED_CHANNELS, TimeSeries, UNIFORM_RTOL, check_physical
from seattune.errors import InputError

#: Upper-neck load cell to occipital condyle lever (m) per dummy type (code positions 11-12).
OC_LEVER_M: Mapping[str, float] = {"BR": 0.01778}

#: schema channel -> regular expression on code positions 3-15 (main location .. direction).
CODE_MAP: Mapping[str, str] = {
    "sled_ax_m_s2": r"SLED.{6}ACX",
    "head_ax_m_s2": r"HEAD(?:00|CG)00..ACX",
    "t1_ax_m_s2": r"(?:T1000000|THSP0100)..ACX",
    "head_vx_rel_m_s": r"HEAD(?:00|CG)00..VEX",
    "hr_force_n": r"HERE.{6}FO[XR]",
    "upper_neck_fx_n": r"NECKUP00..FOX",
    "upper_neck_fz_n": r"NECKUP00..FOZ",
    "upper_neck_my_nm": r"NECKUP00..MOY",
    "lower_neck_fx_n": r"NECKLO00..FOX",
    "lower_neck_my_nm": r"NECKLO00..MOY",
    "seatback_rot_deg": r"SEBA.{6}ANY",
}

#: The code the writer gives each schema channel (BioRID, driver seat, filter class 0: raw).
WRITE_CODES: Mapping[str, str] = {
    "sled_ax_m_s2": "10SLED000000ACX0", "head_ax_m_s2": "11HEAD0000BRACX0",
    "t1_ax_m_s2": "11T1000000BRACX0", "head_vx_rel_m_s": "11HEAD0000BRVEX0",
    "hr_force_n": "11HERE0000BRFOX0", "upper_neck_fx_n": "11NECKUP00BRFOX0",
    "upper_neck_fz_n": "11NECKUP00BRFOZ0", "upper_neck_my_nm": "11NECKUP00BRMOY0",
    "lower_neck_fx_n": "11NECKLO00BRFOX0", "lower_neck_my_nm": "11NECKLO00BRMOY0",
    "seatback_rot_deg": "11SEBA000000ANY0",
}

#: The left and right T1 x-accelerometers (fine location 2 ``LE`` / ``RI``): averaged where both exist.
T1_SIDES: Mapping[str, str] = {"left": r"(?:T10000LE|THSP01LE)..ACX", "right": r"(?:T10000RI|THSP01RI)..ACX"}

#: Extra channel of a read test: the upper-neck moment at the load cell (N*m), before the OC transfer.
LOAD_CELL_MY = "upper_neck_my_loadcell_nm"

_UNITS: Mapping[str, tuple[str, float]] = {
    "m/s**2": ("AC", 1.0), "m/s^2": ("AC", 1.0), "m/s2": ("AC", 1.0), "g": ("AC", 9.80665),
    "N": ("FO", 1.0), "kN": ("FO", 1e3), "daN": ("FO", 10.0),
    "Nm": ("MO", 1.0), "N*m": ("MO", 1.0), "N.m": ("MO", 1.0), "kNm": ("MO", 1e3),
    "m/s": ("VE", 1.0), "km/h": ("VE", 1 / 3.6), "mm/s": ("VE", 1e-3),
    "deg": ("AN", 1.0), "degree": ("AN", 1.0), "°": ("AN", 1.0), "rad": ("AN", 180.0 / math.pi),
}
_FILTER_RANK = {"0": 0, "P": 0, "A": 1, "B": 2, "C": 3, "D": 4}
_HEADER = re.compile(r"\s*([^:]*[^:\s])\s*:(.*)")


@dataclass(frozen=True)
class IsoChannel:
    """One channel file: its code, unit, time axis and samples (as stored)."""

    path: Path
    code: str
    unit: str
    t0: float
    dt: float
    data: np.ndarray
    reference: str = ""  #: the time channel's code where the time axis is explicit, else ""

    @property
    def time(self) -> np.ndarray:
        return self.t0 + self.dt * np.arange(self.data.size)


def find_mme(path: str | os.PathLike) -> Path | None:
    """The ``.mme`` file that ``path`` names, or the single one in the folder ``path``; else None."""
    path = Path(path)
    if path.is_file():
        return path if path.suffix.lower() == ".mme" else None
    if path.is_dir():
        found = sorted(p for p in path.iterdir() if p.suffix.lower() == ".mme")
        if len(found) > 1:
            raise InputError(str(path), f"{len(found)} .mme files ({', '.join(p.name for p in found)}): "
                                        "expected one test per folder; name the .mme file")
        return found[0] if found else None
    return None


def read_channel(path: Path, *, data: bool = True, axis: bool = True) -> IsoChannel:
    """Parse one channel file (header lines ``Key :value``, then one number per line).

    ``data=False`` reads the header only (``data`` is then empty): what picking a channel needs;
    ``axis=False`` does not ask for a time axis (a time channel's own file). Either leaves ``t0``
    and ``dt`` NaN. An explicit time axis (``Reference channel :explicit``) leaves ``t0`` and ``dt`` NaN and names
    the time channel in ``reference`` (:func:`read_isomme` resolves it)."""
    lines = _input.read_bytes(path, "channel file").decode("latin-1").splitlines()  # bounded
    header: dict[str, str] = {}
    start = len(lines)
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        m = _HEADER.fullmatch(line)
        if m is None:
            start = i
            break
        header[m.group(1).strip()] = m.group(2).strip()
    code = header.get("Channel code") or header.get("Name of the channel", "").split(" ")[0]
    if len(code) != 16:
        raise InputError(str(path), f"channel code {code!r}: expected a 16-character ISO-MME code "
                                    "in 'Channel code' (or first in 'Name of the channel')")
    values = []
    for i in range(start if data else len(lines), len(lines)):
        cell = lines[i].strip()
        if not cell:
            continue
        try:
            v = float(cell)
        except ValueError:
            raise InputError(f"{path}:{i + 1}", f"{cell!r} is not a number (channel {code}, sample "
                                                f"{len(values) + 1}): expected a measured value") from None
        if not math.isfinite(v):
            raise InputError(f"{path}:{i + 1}", f"{cell!r}: expected a finite number (channel {code}, "
                                                f"sample {len(values) + 1})")
        values.append(v)

    def number(key: str) -> float:
        raw = header.get(key)
        try:
            v = float(raw)
        except (TypeError, ValueError):
            raise InputError(f"{path}: {key!r}", f"{raw!r}: expected a number (channel {code})") from None
        if not math.isfinite(v):
            raise InputError(f"{path}: {key!r}", f"{raw!r}: expected a finite number (channel {code})")
        return v

    reference = ""
    if header.get("Reference channel", "").lower() == "explicit":
        reference = header.get("Reference channel name", "")
        if data and len(reference) != 16:
            raise InputError(f"{path}: 'Reference channel name'", f"{reference!r}: expected the 16-character "
                                                                  f"code of the time channel (channel {code})")
        dt = t0 = math.nan
    elif not (data and axis):
        dt = t0 = math.nan
    else:
        dt, t0 = number("Sampling interval"), number("Time of first sample")
        if dt <= 0:
            raise InputError(f"{path}: 'Sampling interval'", f"{dt!r} s: expected a positive interval")
    if data and "Number of samples" in header and int(number("Number of samples")) != len(values):
        raise InputError(f"{path}: 'Number of samples'", f"{header['Number of samples']} but "
                                                         f"{len(values)} data lines (channel {code})")
    return IsoChannel(path, code, header.get("Unit", ""), t0, dt, np.array(values), reference)


def _pick(channels: list[IsoChannel], name: str, code: str | None = None) -> IsoChannel | None:
    pattern = re.compile(CODE_MAP[name] if code is None else code)
    hits = [c for c in channels if pattern.fullmatch(c.code[2:15])]
    if not hits:
        return None
    best = min(hits, key=lambda c: (_FILTER_RANK.get(c.code[15], 9), c.code))
    same = [c.path.name for c in hits if c.code == best.code]
    if len(same) > 1:  # which one is meant is not for the file names to decide
        raise InputError(str(best.path.parent), f"channel code {best.code} ({name}) in {len(same)} files "
                                                f"({', '.join(same)}): expected each channel code once")
    return best


class ChannelCountWarning(UserWarning):
    """A header file's ``Number of channels`` disagrees with the channel files found."""


def _declared_count(path: Path, channels: int, folder: Path) -> None:
    """Warn where the ``Number of channels`` of a header file (``.mme``, ``.chn``) is not the
    number of channel files found: a file lost or added by hand. A warning, not an error: each
    channel file describes itself (code, unit, time axis) and a missing mapped channel is an
    error of its own, so what is read stays right; the disagreement is for the user to see."""
    for line in _input.read_bytes(path, "ISO-MME header file").decode("latin-1").splitlines():
        m = _HEADER.fullmatch(line)
        if m and m.group(1).strip() == "Number of channels":
            raw = m.group(2).strip()
            if not raw.isdigit() or int(raw) != channels:
                warnings.warn(f"{path}: 'Number of channels' {raw!r}, but {channels} channel file(s) in {folder}: "
                              "a channel file is missing or one was added; check the test", ChannelCountWarning,
                              stacklevel=3)
            return


def _si(ch: IsoChannel) -> np.ndarray:
    dim = ch.code[12:14]
    unit = _UNITS.get(ch.unit) or _UNITS.get(ch.unit.replace(" ", ""))
    if unit is None or unit[0] != dim:
        expected = [u for u, (d, _) in _UNITS.items() if d == dim]
        raise InputError(f"{ch.path}: 'Unit'", f"{ch.unit!r} for channel {ch.code} ({dim}): "
                                               f"expected one of {', '.join(expected)}")
    return ch.data * unit[1]


_TIME_UNITS = {"s": 1.0, "ms": 1e-3}


def _load(header: IsoChannel, headers: list[IsoChannel]) -> IsoChannel:
    """The channel of ``header`` read in full, an explicit time axis taken from its time channel."""
    ch = read_channel(header.path)
    if not ch.reference:
        return ch
    where = f"{ch.path}: 'Reference channel name'"
    tch = next((c for c in headers if c.code == ch.reference), None)
    if tch is None:
        raise InputError(where, f"{ch.reference!r}: no channel file has that code (time channel of {ch.code})")
    tch = read_channel(tch.path, axis=False)
    scale = _TIME_UNITS.get(tch.unit.strip() or "s")
    if scale is None:
        raise InputError(f"{tch.path}: 'Unit'", f"{tch.unit!r} for time channel {tch.code}: expected s or ms")
    t = tch.data * scale
    steps = np.diff(t)
    if t.size != ch.data.size or t.size < 2:
        raise InputError(str(tch.path), f"time channel {tch.code} has {t.size} samples, channel {ch.code} "
                                        f"{ch.data.size}: expected one time per sample")
    dt = (t[-1] - t[0]) / (t.size - 1)
    if not dt > 0 or np.max(np.abs(steps - dt)) > UNIFORM_RTOL * dt:
        raise InputError(str(tch.path), f"time channel {tch.code}: steps from {steps.min()!r} to "
                                        f"{steps.max()!r} s, expected uniform increasing steps")
    return replace(ch, t0=float(t[0]), dt=float(dt))


def read_isomme(path: str | os.PathLike, *, oc_lever_m: float | None = None) -> TimeSeries:
    """Read an ISO-MME test (its ``.mme`` file or the folder holding it) as a :class:`TimeSeries`.

    ``oc_lever_m``: the upper-neck load cell to OC lever (m); default by dummy type from
    :data:`OC_LEVER_M` (an unknown dummy type without ``oc_lever_m`` is an error).
    """
    mme = find_mme(path)
    if mme is None:
        raise InputError(str(path), "no .mme file: expected an ISO-MME test (the .mme file or its folder)")
    folder = next((p for p in mme.parent.iterdir() if p.is_dir() and p.name.lower() == "channel"), None)
    if folder is None:
        raise InputError(str(mme), f"no 'Channel' folder beside it in {mme.parent}: expected the "
                                   "ISO-MME channel files in <test folder>/Channel/")
    channels = [read_channel(p, data=False) for p in sorted(folder.iterdir())
                if p.is_file() and re.fullmatch(r"\.\d{3}", p.suffix)]
    picked = {name: _pick(channels, name) for name in CODE_MAP}
    sides = {side: _pick(channels, "t1_ax_m_s2", code) for side, code in T1_SIDES.items()}
    if picked["t1_ax_m_s2"] is None:  # a T1 side stands in for the centre channel
        picked["t1_ax_m_s2"] = sides["left"] or sides["right"]
    missing = [n for n in REQUIRED_CHANNELS if n != "time_s" and picked[n] is None]
    if missing:
        raise InputError(str(mme), "missing channel(s): " + "; ".join(
            f"{n} (ISO code ??{CODE_MAP[n]}?)" for n in missing) + f"; found {len(channels)} channel(s): "
            + ", ".join(c.code for c in channels[:12]))
    for header in [mme, *(p for p in folder.iterdir() if p.suffix.lower() == ".chn" and p.is_file())]:
        _declared_count(header, len(channels), folder)
    both = all(sides.values())
    found = {n: _load(c, channels) for n, c in picked.items() if c is not None}
    if both:
        found.update({f"t1_{side}": _load(c, channels) for side, c in sides.items()})
    ref = found["head_ax_m_s2"]
    for name, ch in found.items():
        if ch.data.size != ref.data.size or abs(ch.dt - ref.dt) > UNIFORM_RTOL * ref.dt \
                or abs(ch.t0 - ref.t0) > 0.5 * ref.dt:
            raise InputError(str(ch.path), f"channel {ch.code} has {ch.data.size} samples every {ch.dt!r} s "
                                           f"from {ch.t0!r} s, expected the time axis of {ref.code} "
                                           f"({ref.data.size} every {ref.dt!r} s from {ref.t0!r} s)")
    out = {"time_s": ref.time}
    out.update({name: _si(ch) for name, ch in found.items()})
    if both:  # Euro NCAP CP 005: the mean of the left and right T1 accelerometers
        out["t1_ax_m_s2"] = 0.5 * (out.pop("t1_left") + out.pop("t1_right"))
    check_physical(out, lambda name, i: f"{found[name].path}: sample {i} (channel {found[name].code})")
    out["hr_force_n"] = np.abs(out["hr_force_n"])
    if "seatback_rot_deg" in out:  # rotation from the angle at T0 (the channel may hold the absolute angle)
        at_t0 = np.flatnonzero(ref.time >= -1e-6 * ref.dt)
        if at_t0.size:  # (a record without T0 is refused by the schema)
            out["seatback_rot_deg"] = out["seatback_rot_deg"] - out["seatback_rot_deg"][at_t0[0]]
    my = found["upper_neck_my_nm"]
    if oc_lever_m is None:
        dummy = my.code[10:12]
        if dummy not in OC_LEVER_M:
            raise InputError(f"{my.path}: channel {my.code}", f"dummy type {dummy!r} has no known upper-neck "
                                                              f"to OC lever ({', '.join(OC_LEVER_M)} known): "
                                                              "give it (--oc-lever)")
        oc_lever_m = OC_LEVER_M[dummy]
    out[LOAD_CELL_MY] = out["upper_neck_my_nm"]
    out["upper_neck_my_nm"] = out["upper_neck_my_nm"] - out["upper_neck_fx_n"] * oc_lever_m
    return TimeSeries(out, source=str(mme))


def write_isomme(folder: str | os.PathLike, ts: Mapping[str, np.ndarray], *, test: str = "SEATTUNE",
                 oc_lever_m: float = OC_LEVER_M["BR"]) -> Path:
    """Write the mapped channels of ``ts`` as an ISO-MME test (BioRID codes, raw filter class).

    The upper-neck moment is written at the load cell (``My_OC + Fx * d``), as a BioRID
    measures it, so :func:`read_isomme` gives ``ts`` back. Returns the ``.mme`` path.
    """
    if not isinstance(ts, TimeSeries):
        ts = TimeSeries(ts, source=str(folder))
    folder = Path(folder)
    names = [n for n in WRITE_CODES if n in ts]
    dt, t0 = ts.dt, float(ts.time[0])
    mme = folder / f"{test}.mme"
    _io.write_text(mme, "".join(f"{k:<28}:{v}\n" for k, v in (
        ("Data format edition number", "1.6"), ("Laboratory test ref. number", test),
        ("Title", f"time series {ts.source} written by seattune"), ("Number of channels", len(names)))))
    chn = [f"{'Instrumentation standard':<28}:ISO/TS 13499\n", f"{'Number of channels':<28}:{len(names)}\n"]
    for k, name in enumerate(names, start=1):
        data = np.asarray(ts[name], dtype=float)
        if name == "upper_neck_my_nm":
            data = data + np.asarray(ts["upper_neck_fx_n"]) * oc_lever_m
        code = WRITE_CODES[name]
        unit = {"AC": "m/s**2", "FO": "N", "MO": "Nm", "VE": "m/s", "AN": "deg"}[code[12:14]]
        chn.append(f"{f'Name of channel {k:03d}':<28}:{code} / {name}\n")
        head = (("Name of the channel", f"{code} {name}"), ("Channel code", code), ("Unit", unit),
                ("Reference system", "SAE J211"), ("Time of first sample", repr(t0)),
                ("Sampling interval", repr(dt)), ("Number of samples", data.size))
        _io.write_text(folder / "Channel" / f"{test}.{k:03d}",
                       "".join(f"{key:<28}:{v}\n" for key, v in head) + "".join(f"{v!r}\n" for v in data.tolist()))
    _io.write_text(folder / "Channel" / f"{test}.chn", "".join(chn))
    return mme
