"""Head-neck component validation: the occupant's neck driven at T1, rated on test corridors.

Data flow: :func:`read_t1_accel` (the T1 pulse CSV ``time_s,t1_ax_m_s2``) -> :class:`NeckSimulator`
(``model/neck.py`` integrated by the seat model's RK4, 0.1 ms steps) -> the response
(:data:`RESPONSE_COLUMNS`, written by :func:`write_response`) -> with a corridor file,
:func:`rate` (``simulation/corridors.py``: fraction inside, peak band, ISO/TS 18571) and
:func:`plot_response`. :func:`validate` does all of it for ``seattune validate neck``.

Muscles are off unless asked for (PMHS have no muscle tone): off sets the active neck-muscle
damping ``occupant.muscle.c_active`` to 0; on uses the occupant's muscle law with its parameters.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Mapping

import casadi as ca
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from seattune import _io
from seattune.errors import InputError, SimulationError
from seattune.model.neck import NeckModel, build_neck_model
from seattune.model.parameters import ParameterSet
from seattune.simulation import _cache
from seattune.simulation.corridors import WINDOW_S, assess, midline
from seattune.simulation.integrator import N_INPUTS, ROW, build_output_step

T1_COLUMNS = ("time_s", "t1_ax_m_s2")
RESPONSE_COLUMNS = ("time_s", "head_t1_angle_deg", "head_t1_retraction_mm",
                    "c2c3_deg", "c3c4_deg", "c4c5_deg", "c5c6_deg", "c6c7_deg",
                    "c7t1_deg", "c1c2_deg", "occ1_deg", "t1_ax_m_s2")
"""Columns of ``response.csv``: those of the corridors first, then the other joints and the input."""
TARGET_CHANNELS = ("head_t1_angle_deg", "head_t1_retraction_mm")
TARGET_FRACTION = 0.70
MUSCLE_OFF = {"occupant.muscle.c_active": 0.0}


def read_t1_accel(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Times (s, strictly increasing) and T1 x-accelerations (m/s^2, forward positive) of the CSV
    ``path`` with the header ``time_s,t1_ax_m_s2``."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(str(path), f"not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    rows = [(i, r) for i, r in enumerate(csv.reader(text.splitlines()), start=1) if r and any(f.strip() for f in r)]
    if not rows:
        raise InputError(str(path), f"empty; expected the header {','.join(T1_COLUMNS)} and rows")
    header = [h.strip() for h in rows[0][1]]
    missing = [c for c in T1_COLUMNS if c not in header]
    if missing:
        raise InputError(str(path), f"header {','.join(header)!r}: missing column(s) {', '.join(missing)}; "
                                    f"expected {','.join(T1_COLUMNS)}")
    it, ia = header.index("time_s"), header.index("t1_ax_m_s2")
    t, a = [], []
    for line, r in rows[1:]:
        try:
            tv, av = float(r[it]), float(r[ia])
        except (ValueError, IndexError):
            raise InputError(f"{path}:{line}", f"row {','.join(r)!r}: expected numbers in the columns "
                                               f"{','.join(T1_COLUMNS)}") from None
        if not (math.isfinite(tv) and math.isfinite(av)):
            raise InputError(f"{path}:{line}", f"row {','.join(r)!r}: expected finite numbers")
        if t and tv <= t[-1]:
            raise InputError(f"{path}:{line}", f"time_s {tv:g} after {t[-1]:g}: expected strictly increasing times")
        t.append(tv)
        a.append(av)
    if len(t) < 2:
        raise InputError(str(path), f"{len(t)} data row(s); expected at least 2")
    return np.asarray(t), np.asarray(a)


@dataclass(frozen=True)
class NeckOptions:
    """Options of the head-neck simulation driven by a prescribed T1 motion: duration, step (s), and
    whether the neck muscles act."""

    duration_s: float = 0.150
    step_s: float = 1.0e-4
    muscles: bool = False
    jit: bool = True

    @property
    def n_steps(self) -> int:
        return int(round(self.duration_s / self.step_s))


class NeckSimulator:
    """The compiled head-neck model of one occupant and one set of options; runs any T1 pulse
    with any parameter values (the occupant's defaults where none are given)."""

    def __init__(self, occupant: str = "m50", options: NeckOptions | None = None,
                 model: NeckModel | None = None):
        self.options = options or NeckOptions()
        self.model = model or build_neck_model(occupant)

    @cached_property
    def _trajectory(self) -> ca.Function:
        step = build_output_step(self.model)
        if self.options.jit:
            step = _cache.compiled(f"neck-output-step-{self.model.occupant}", step)
        return step.mapaccum("steps", self.options.n_steps)

    def parameters(self, values: Mapping[str, float] | None = None, origin: str = "parameters") -> ParameterSet:
        """The parameter set: defaults, ``values``, then (muscles off) c_active = 0."""
        merged = {**(values or {}), **({} if self.options.muscles else MUSCLE_OFF)}
        return ParameterSet(self.model.parameters, merged, origin=origin)

    def run(self, t1_time: np.ndarray, t1_accel: np.ndarray, values: Mapping[str, float] | None = None,
            pset: ParameterSet | None = None) -> dict[str, np.ndarray]:
        """The response (RESPONSE_COLUMNS -> arrays, every step from 0) to the T1 pulse (linear
        between its points, 0 outside them)."""
        pset = pset or self.parameters(values)
        n, h = self.options.n_steps, self.options.step_s
        t = np.arange(n + 1) * h
        acc = lambda s: np.interp(s, t1_time, t1_accel, left=0.0, right=0.0)  # noqa: E731
        U = np.zeros((N_INPUTS, n))
        U[ROW.t], U[ROW.h] = t[:-1], h
        U[ROW.a_f], U[ROW.a_f_mid], U[ROW.a_f_end] = acc(t[:-1]), acc(t[:-1] + h / 2), acc(t[1:])
        U[ROW.control_period] = h
        p = np.asarray(pset.vector(), dtype=float)
        x0 = np.zeros(self.model.n_states)
        X, Y = (np.asarray(v) for v in self._trajectory(x0, ca.repmat(p, 1, n), U))
        nq = self.model.n_states // 2
        ok = np.all(np.isfinite(X), axis=0) & np.all(np.abs(X[:nq]) < 10.0, axis=0)
        if not ok.all():
            bad = int(np.argmax(~ok))
            raise SimulationError(f"head-neck model: the simulation blew up at t = {(bad + 1) * h:.4f} s; "
                                  "likely cause: neck stiffness or damping too high for the 0.1 ms step "
                                  f"(k_scale {pset['occupant.neck.k_scale']:g}, c_scale {pset['occupant.neck.c_scale']:g})")
        y_end = np.asarray(self.model.output_fn(X[:, -1], p, t[-1], acc(t[-1]), 0.0)).ravel()
        Y = np.hstack([Y, y_end[:, None]])
        out = {"time_s": t}
        out.update({name: Y[i] for i, name in enumerate(self.model.outputs)})
        return {c: out[c] for c in RESPONSE_COLUMNS}


def write_response(path: str | Path, response: Mapping[str, np.ndarray]) -> None:
    """``response.csv``: RESPONSE_COLUMNS, one row per step (atomic)."""
    lines = [",".join(RESPONSE_COLUMNS)]
    data = np.column_stack([response[c] for c in RESPONSE_COLUMNS])
    lines += [",".join(f"{v:.6g}" for v in row) for row in data]
    _io.write_text(path, "\n".join(lines) + "\n")


def rate(response: Mapping[str, np.ndarray], corridors: Mapping[str, np.ndarray]) -> dict:
    """Per corridor channel the response has: :func:`~seattune.simulation.corridors.assess`; and
    the targets (head-T1 angle and retraction inside over >= 70 % of 0-125 ms, peaks in band)."""
    channels = {}
    for name, poly in corridors.items():
        if name in response:
            channels[name] = assess(poly, response["time_s"], response[name])
    targets = {name: {"fraction_inside_ok": channels[name]["fraction_inside"] >= TARGET_FRACTION,
                      "peak_inside": channels[name]["peak_inside"]}
               for name in TARGET_CHANNELS if name in channels}
    return {"window_s": list(WINDOW_S), "target_fraction_inside": TARGET_FRACTION,
            "channels": channels, "targets": targets,
            "targets_met": bool(targets) and all(all(v.values()) for v in targets.values())}


def rating_table(rating: dict) -> str:
    """The printed table: per channel fraction inside, peak and band, ISO/TS 18571 scores."""
    head = (f"{'channel':24s} {'inside':>7s} {'peak':>8s} {'at ms':>6s} {'band':>17s} {'in':>3s} "
            f"{'ISO':>5s} {'corr':>5s} {'phase':>5s} {'mag':>5s} {'slope':>5s}")
    lines = [head]
    for name, c in rating["channels"].items():
        iso = c["iso18571"]
        band = f"[{c['peak_band'][0]:.1f}, {c['peak_band'][1]:.1f}]"
        lines.append(f"{name:24s} {100 * c['fraction_inside']:6.1f}% {c['peak']:8.2f} {1000 * c['peak_time_s']:6.1f} "
                     f"{band:>17s} {'yes' if c['peak_inside'] else 'no':>3s} {iso['overall']:5.3f} "
                     f"{iso['corridor']:5.3f} {iso['phase']:5.3f} {iso['magnitude']:5.3f} {iso['slope']:5.3f}")
    met = "met" if rating["targets_met"] else "missed"
    lines.append(f"targets (head-T1 angle and retraction inside >= {100 * TARGET_FRACTION:.0f} % of "
                 f"{1000 * WINDOW_S[0]:.0f}-{1000 * WINDOW_S[1]:.0f} ms, peaks in band): {met}")
    return "\n".join(lines)


_LABELS = {"head_t1_angle_deg": "head-T1 angle (deg, extension +)",
           "head_t1_retraction_mm": "head-T1 retraction (mm, rearward -)"}


def plot_response(runs: Mapping[str, Mapping[str, np.ndarray]], corridors: Mapping[str, np.ndarray] | None,
                  path: str | os.PathLike | None = None, title: str = "") -> Figure:
    """The response channels of each run (label -> response), over the corridors (filled
    polygons, mid-line dashed) where given; one panel per corridor channel (else per target)."""
    names = [c for c in (corridors or {}) if c in RESPONSE_COLUMNS] or list(TARGET_CHANNELS)
    ncol = 2 if len(names) <= 2 else 3
    nrow = -(-len(names) // ncol)
    fig = Figure(figsize=(4.2 * ncol, 3.0 * nrow), layout="constrained")
    axes = fig.subplots(nrow, ncol, squeeze=False).ravel()
    for ax, name in zip(axes, names):
        if corridors and name in corridors:
            poly = corridors[name]
            ax.add_patch(Polygon(poly * [1000.0, 1.0], closed=True, facecolor="0.85", edgecolor="0.6",
                                 label="corridor"))
            tm = np.linspace(poly[:, 0].min(), poly[:, 0].max(), 400)
            ax.plot(1000 * tm, midline(poly, tm), "k--", lw=0.8, label="mid-line")
        for i, (label, r) in enumerate(runs.items()):
            ax.plot(1000 * r["time_s"], r[name], color=f"C{i}", lw=1.4, label=label)
        ax.axvspan(1000 * WINDOW_S[1], 1000 * max(r["time_s"][-1] for r in runs.values()), color="0.95", zorder=0)
        ax.set_xlabel("time (ms)")
        ax.set_ylabel(_LABELS.get(name, name.replace("_deg", "").upper() + " angle (deg, extension +)"))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in axes[len(names):]:
        ax.set_visible(False)
    if title:
        fig.suptitle(title, fontsize=10)
    if path is not None:
        _io.save_figure(fig, path, dpi=120)
    return fig


def validate(t1_file: Path, out_dir: Path, corridor_file: Path | None = None, *, muscles: bool = False,
             values: Mapping[str, float] | None = None, occupant: str = "m50",
             params_origin: str = "parameters") -> dict:
    """``seattune validate neck``: run, write ``response.csv`` (and, with corridors,
    ``response.png`` and ``rating.json``); returns the rating (empty without corridors)."""
    from seattune.simulation.corridors import read_corridors

    t1, a1 = read_t1_accel(t1_file)
    corridors = read_corridors(corridor_file) if corridor_file is not None else None
    sim = NeckSimulator(occupant, NeckOptions(muscles=muscles))
    pset = sim.parameters(values, origin=params_origin)
    response = sim.run(t1, a1, pset=pset)
    rating = rate(response, corridors) if corridors else {}
    out_dir.mkdir(parents=True, exist_ok=True)
    write_response(out_dir / "response.csv", response)
    label = f"model ({occupant}, muscles {'on' if muscles else 'off'})"
    plot_response({label: response}, corridors, out_dir / "response.png",
                  title=f"head-neck on T1 pulse {Path(t1_file).name}")
    if corridors:
        rating = {"t1_accel": str(t1_file), "corridors": str(corridor_file), "occupant": occupant,
                  "muscles": muscles, "gravity": True, **rating,
                  "parameters": {k: pset[k] for k in ("occupant.neck.k_scale", "occupant.neck.c_scale",
                                                      "occupant.muscle.c_active", "occupant.OCC1.k",
                                                      "occupant.C7T1.k")}}
        _io.write_json(out_dir / "rating.json", rating)
    return rating
