r"""Where is the exact objective rough? Line scans with one roughness source switched off at a time.

Along one parameter line (log-spaced), every variant simulates the chosen pulses, computes the
criteria and the study's ``score_margin`` objective, and writes per point the objective, each
pulse's points and criteria (``<out>/<tag>_<variant>.csv``); the summary
(``<out>/<tag>_summary.csv`` and ``.json``) gives for the objective, each pulse's points and
each criterion of each pulse: the total variation TV = sum |f_{k+1} - f_k|, the net change
|f_end - f_start|, TV/net (1 for a monotone line), the number of slope sign changes and the
largest single jump; and the mean run time per pulse of the variant.

Variants (each switches off ONE source; ``exact`` is the evaluation model as shipped):

* ``exact``: the model, criteria and score as evaluated (1 ms control period, hard switches);
* ``control_0.1ms``: the controller sampled at 0.1 ms (``SimulationOptions.control_period_s``);
* ``smooth_<site>``: only that switch site of the model smoothed with width ``eps x scale``
  (``ModelOptions.switch_eps``, sites in ``model/_smooth.py`` SWITCH_SITES: akpc, sliding,
  held, effective_mass, damper_sign, damper_clip, contact);
* ``smooth_time_max``: the criteria's maxima over time replaced by log-sum-exp maxima of
  temperature ``eps x scale`` (the scale of each criterion, ``criteria/definitions.py``);
* ``smooth_score``: the sliding scales' (and margins') clip to [0, 1] smoothed with width
  ``0.1 eps`` (as ``criteria/backend.py`` Smooth.clip01);
* ``all_smoothed``: every one of the above at once (what roughness is left).

None of these changes any default: they are experiment flags. Run (results/gradient/roughness):

    python -m seattune.benchmarks.roughness --param control.Kv --lower 100 --upper 628 \\
        --points 41 --pulses all --out results/gradient/roughness
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from seattune.criteria import definitions as D
from seattune.criteria.backend import Exact
from seattune.model._smooth import SWITCH_SITES

ROUGH_24 = ("ISOSCE24", "BMHL24", "SN24", "RLT24", "TBS24", "WPM24", "BMHLE24")
"""The pulses whose points are rough along Kv (measured, issue 19): the 24 km/h ones."""
VARIANT_PULSES = (*ROUGH_24, "SN16", "TR24")
"""The pulse set ``--pulses variants``: the rough 24 km/h pulses plus SN16 and TR24."""


class SmoothTimeMax(Exact):
    """The exact criteria except the maximum over time: log-sum-exp of temperature eps x scale."""

    def __init__(self, eps: float):
        self.eps = eps

    def max(self, x, scale: float) -> float:
        from scipy.special import logsumexp

        t = self.eps * scale
        return float(t * logsumexp(np.asarray(x, dtype=float) / t))


class SmoothSlidingScale(Exact):
    """The exact score except the clip to [0, 1] of the sliding scales: softplus of width w."""

    def __init__(self, eps: float):
        self.eps = eps

    def clip01(self, x, scale: float) -> float:
        w = self.eps * scale
        sp = lambda z: max(z, 0.0) + math.log1p(math.exp(-abs(z)))  # noqa: E731
        return x + w * sp(-x / w) - w * sp((x - 1) / w)


@dataclass(frozen=True)
class Variant:
    """One way of computing the objective along a line: which switch sites are smoothed, the control
    period, and whether the criteria's maxima and the sliding scale are smoothed."""

    name: str
    sites: tuple = ()                  # model switch sites smoothed: ((site, eps), ...)
    control_period_s: float = 1e-3  # the model's rate before issue #19: the tables' "exact" rows
    time_max_eps: float = 0.0          # > 0: log-sum-exp maxima in the criteria
    score_eps: float = 0.0             # > 0: smooth sliding scale

    @property
    def simulation(self) -> tuple:
        """What the simulation depends on (variants that share it share the runs)."""
        return (self.sites, self.control_period_s)


def variants(eps: float, time_max_eps: float = 0.1) -> dict[str, Variant]:
    """The variants (module docstring); ``eps`` for the model's sites and the score,
    ``time_max_eps`` for the criteria's maxima (a log-sum-exp over ~4000 samples overshoots by
    up to T ln 4000, so its temperature is kept smaller)."""
    out = [Variant("exact"), Variant("control_0.1ms", control_period_s=1e-4)]
    out += [Variant(f"smooth_{site}", sites=((site, eps),)) for site in SWITCH_SITES]
    out += [Variant("smooth_time_max", time_max_eps=time_max_eps), Variant("smooth_score", score_eps=eps)]
    out.append(Variant("all_smoothed", sites=tuple((s, eps) for s in SWITCH_SITES), control_period_s=1e-4,
                       time_max_eps=time_max_eps, score_eps=eps))
    return {v.name: v for v in out}


def combined(table: dict[str, Variant], name: str) -> Variant:
    """``a+b+...``: the variants a, b, ... at once (sites joined, the shortest control period,
    the smoothing of the criteria and the score of whichever sets it)."""
    parts = [table[n] for n in name.split("+")]
    return Variant(name, sites=tuple(dict(s for v in parts for s in v.sites).items()),
                   control_period_s=min(v.control_period_s for v in parts),
                   time_max_eps=max(v.time_max_eps for v in parts), score_eps=max(v.score_eps for v in parts))


def line_summary(values) -> dict:
    """TV, net change, TV/net, slope sign changes and largest single jump of a sequence."""
    f = np.asarray(values, dtype=float)
    d = np.diff(f)
    tv = float(np.abs(d).sum())
    net = float(abs(f[-1] - f[0]))
    s = np.sign(d[np.abs(d) > 1e-12 * max(1.0, float(np.abs(f).max()))])
    return {"tv": tv, "net": net, "tv_over_net": tv / net if net > 0 else (math.inf if tv > 0 else 1.0),
            "sign_changes": int(np.count_nonzero(s[1:] != s[:-1])), "max_jump": float(np.abs(d).max()) if d.size else 0.0}


def criteria_of(ts, backend, windows) -> dict:
    """The criteria of ``ts`` with ``backend`` (as :func:`seattune.criteria.compute_criteria`)."""
    from seattune.criteria import whiplash as W

    t = ts.time
    signal = D.filtered_signals(ts, lambda name, x, cfc: W._filtered(ts, name, cfc))
    win, contact = W.criterion_windows(t, ts["hr_force_n"], signal("head_vx_rel_m_s"), windows, source=ts.source)
    values = D.evaluate(backend, W.window_inputs(signal, win, contact, t, ts.dt, frozenset(ts)))
    return {k: (None if v is None else float(v)) for k, v in values.items()}


def pulse_points(backend, crit, limits, margin_weight: float) -> tuple[float, float]:
    """(points, margin term) of one pulse: the score with ``backend`` and ``margin_weight`` x the
    HPL headroom (0 on a capped pulse), as the ``score_margin`` objective (optimize/problem.py)."""
    from seattune.scoring import rules

    cap_list = rules.caps(backend, crit, limits)
    pts, _ = rules.total(backend, rules.criterion_points(backend, crit, limits), cap_list,
                         rules.deduction(backend, crit, limits))
    capped = any(bool(x) for _, x in cap_list)
    return float(pts), 0.0 if capped else margin_weight * float(rules.hpl_margin(backend, crit, limits))


class LineScan:
    """The study's objective along ``param`` for each variant (module docstring)."""

    def __init__(self, study_path: str, pulses: str):
        from seattune.optimize.problem import TuningProblem
        from seattune.optimize.study import load_study
        from seattune.errors import InputError

        self.study = load_study(study_path)
        o = self.study.objectives[0]
        if o.kind != "score_margin" or o.margin != "hpl":
            raise InputError(f"{study_path}: objectives[0]", f"kind {o.kind!r} margin {o.margin!r}: "
                             "the roughness scan computes score_margin with margin 'hpl'")
        self.margin_weight = o.margin_weight
        problem = TuningProblem(self.study, n_jobs=1)
        self.protocol = problem.protocol
        names = [p.name for p in problem.pulses]
        chosen = names if pulses == "all" else list(VARIANT_PULSES) if pulses == "variants" else pulses.split(",")
        unknown = [n for n in chosen if n not in names]
        if unknown:
            raise InputError("--pulses", f"{','.join(unknown)}: not in the study's pulse set ({','.join(names)})")
        idx = [names.index(n) for n in chosen]
        self.pulses = [problem.pulses[i] for i in idx]
        w = problem.weights[idx]
        self.weights = w / w.sum()
        from seattune.pulses.library import pulse_metrics
        from seattune.scoring.euroncap import assign_limit_set

        self.limits = [self.protocol.limit_sets[assign_limit_set(p.name, pulse_metrics(p).delta_v_kmh, self.protocol)]
                       for p in self.pulses]
        self._sims: dict = {}

    def simulator(self, v: Variant):
        from seattune.model.system import ModelOptions, build_model
        from seattune.simulation.simulator import SimulationOptions, Simulator

        if v.simulation not in self._sims:
            model = build_model(ModelOptions(seat=self.study.seat, controller=self.study.controller,
                                             switch_eps=v.sites))
            self._sims[v.simulation] = Simulator(model, SimulationOptions(control_period_s=v.control_period_s))
        return self._sims[v.simulation]

    def run(self, param: str, xs, chosen: list[Variant], echo=print) -> dict[str, list[dict]]:
        """Variant name -> one row per point: value, objective, per pulse points and criteria."""
        rows = {v.name: [] for v in chosen}
        seconds = {v.name: [] for v in chosen}
        groups: dict = {}
        for v in chosen:
            groups.setdefault(v.simulation, []).append(v)
        windows = self.protocol.criterion_windows
        for group in groups.values():
            sim = self.simulator(group[0])
            for x in xs:
                params = {**self.study.fixed, param: float(x)}
                per = {v.name: {"value": float(x), "objective": 0.0} for v in group}
                for pulse, w, lim in zip(self.pulses, self.weights, self.limits):
                    t0 = time.perf_counter()
                    ts = sim.run(pulse, params).timeseries
                    dt = time.perf_counter() - t0
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        exact_crit = criteria_of(ts, Exact(), windows)
                        for v in group:
                            seconds[v.name].append(dt)
                            crit = exact_crit if v.time_max_eps == 0 else criteria_of(ts, SmoothTimeMax(v.time_max_eps), windows)
                            backend = Exact() if v.score_eps == 0 else SmoothSlidingScale(v.score_eps)
                            pts, margin = pulse_points(backend, crit, lim, self.margin_weight)
                            r = per[v.name]
                            r["objective"] += w * (pts + margin)
                            r[f"{pulse.name}.points"] = pts
                            r.update({f"{pulse.name}.{k}": c for k, c in crit.items() if c is not None and math.isfinite(c)})
                for v in group:
                    rows[v.name].append(per[v.name])
                echo(f"  {param} = {x:.6g}: " + ", ".join(f"{v.name} {per[v.name]['objective']:.5f}" for v in group))
        self.seconds_per_pulse = {k: float(np.median(s)) for k, s in seconds.items()}  # median: not the compile
        return rows


def compare_criteria(scan: "LineScan", variant: Variant, echo=print) -> list[dict]:
    """Every criterion and the points of each of ``scan``'s pulses at the study's fixed values
    over the model defaults, exact against ``variant`` (and the run time per pulse of each)."""
    out = []
    for v in (Variant("exact"), variant):
        sim = scan.simulator(v)
        for pulse, lim in zip(scan.pulses, scan.limits):
            sim.run(pulse, dict(scan.study.fixed))  # compiled and warm before the timing
            t0 = time.perf_counter()
            ts = sim.run(pulse, dict(scan.study.fixed)).timeseries
            dt = time.perf_counter() - t0
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                crit = criteria_of(ts, Exact(), scan.protocol.criterion_windows)
            pts, margin = pulse_points(Exact(), crit, lim, scan.margin_weight)
            out.append({"variant": v.name, "pulse": pulse.name, "seconds": dt, "points": pts,
                        "margin": margin, **crit})
    base = {r["pulse"]: r for r in out if r["variant"] == "exact"}
    for r in out:
        if r["variant"] != "exact":
            b = base[r["pulse"]]
            echo(f"{r['pulse']}: " + ", ".join(
                f"{k} {b[k]:.4g} -> {r[k]:.4g}" for k in r if k not in ("variant", "pulse")
                and isinstance(r[k], float) and math.isfinite(r[k]) and math.isfinite(b[k])))
    return out


def summarise(rows: dict[str, list[dict]], seconds_per_pulse: dict) -> list[dict]:
    """One summary row per (variant, quantity): objective, ``<pulse>.points``, ``<pulse>.<criterion>``."""
    out = []
    for name, pts in rows.items():
        for key in pts[0]:
            if key == "value":
                continue
            vals = [r.get(key, math.nan) for r in pts]
            if not np.all(np.isfinite(vals)):
                continue
            out.append({"variant": name, "quantity": key, **line_summary(vals),
                        "seconds_per_pulse": seconds_per_pulse.get(name, math.nan)})
    return out


def markdown_table(summary_files) -> str:
    """The per-variant table of docs/model.md from ``<tag>_summary.json`` files (one line each):
    the objective's TV/net, slope sign changes and largest jump per line, and per line the
    criteria whose TV/net (mean over the pulses, each capped at 50) the variant lowers by more
    than a quarter against ``exact`` (the criteria that source makes rough) or raises by more."""
    lines = [json.loads(Path(f).read_text()) for f in summary_files]
    names = list(dict.fromkeys(s["variant"] for d in lines for s in d["summary"]))
    head = "| variant | " + " | ".join(f"{d['scan']['param']} obj. TV/net (sign ch., max jump) | rougher without it / smoother"
                                       for d in lines) + " |"
    out = [head, "|" + "---|" * (1 + 2 * len(lines))]

    def crit_means(d, variant):
        acc: dict = {}
        for s in d["summary"]:
            if s["variant"] == variant and "." in s["quantity"]:
                c = s["quantity"].split(".", 1)[1]
                acc.setdefault(c, []).append(min(s["tv_over_net"], 50.0))
        return {c: float(np.mean(v)) for c, v in acc.items()}

    for name in names:
        cells = []
        for d in lines:
            obj = [s for s in d["summary"] if s["variant"] == name and s["quantity"] == "objective"]
            if not obj:
                cells += ["-", "-"]
                continue
            o = obj[0]
            cells.append(f"{o['tv_over_net']:.2f} ({o['sign_changes']}, {o['max_jump']:.3f})")
            base, mine = crit_means(d, "exact"), crit_means(d, name)
            lower = [f"{c} {base[c]:.1f}->{mine[c]:.1f}" for c in mine if c in base and mine[c] < 0.75 * base[c]]
            higher = [f"{c} {base[c]:.1f}->{mine[c]:.1f}" for c in mine if c in base and mine[c] > 1.33 * base[c]]
            cells.append(("smoother: " + ", ".join(lower) if lower else "") + ("; rougher: " + ", ".join(higher) if higher else "")
                         if name != "exact" else ", ".join(f"{c} {v:.1f}" for c, v in sorted(base.items(), key=lambda kv: -kv[1])[:6]))
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def write_csv(path: Path, rows: list[dict]) -> None:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    tmp = path.with_suffix(path.suffix + ".tmp")
    with tmp.open("w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=keys)
        wr.writeheader()
        wr.writerows(rows)
    tmp.replace(path)


def main(argv=None) -> int:
    from seattune.errors import InputError

    ap = argparse.ArgumentParser(prog="python -m seattune.benchmarks.roughness", description=__doc__.split("\n")[0])
    ap.add_argument("--study", default="studies/quickstart.toml")
    ap.add_argument("--param", default="control.Kv")
    ap.add_argument("--lower", type=float, default=100.0)
    ap.add_argument("--upper", type=float, default=628.0)
    ap.add_argument("--points", type=int, default=41)
    ap.add_argument("--linear", action="store_true", help="linearly spaced points (default: log-spaced)")
    ap.add_argument("--pulses", default="all", help="all, variants (the 7 rough 24 km/h pulses, SN16, TR24) or a comma list")
    ap.add_argument("--variants", default="exact",
                    help="comma list (a+b: both at once), or all: " + ", ".join(variants(1.0)))
    ap.add_argument("--eps", type=float, default=1.0, help="smoothing width of the model's sites and the score (x each switch's scale)")
    ap.add_argument("--time-max-eps", type=float, default=0.1, help="temperature of the smooth time maxima (x each criterion's scale)")
    ap.add_argument("--out", default="results/gradient/roughness")
    ap.add_argument("--compare", default=None, metavar="VARIANT",
                    help="instead of a line: every criterion of --pulses at the study's start, exact against VARIANT")
    ap.add_argument("--table", nargs="+", default=None, metavar="SUMMARY_JSON",
                    help="print the markdown table of these summaries and exit")
    a = ap.parse_args(argv)
    if a.table:
        print(markdown_table(a.table))
        return 0
    try:
        table = variants(a.eps, a.time_max_eps)
        chosen = list(table) if a.variants == "all" else a.variants.split(",")
        bad = [n for n in chosen if any(part not in table for part in n.split("+"))]
        if bad:
            raise InputError("--variants", f"{','.join(bad)}: expected a comma list of {', '.join(table)} "
                             "(or several joined by +) or all")
        table.update({n: combined(table, n) for n in chosen if "+" in n})
        if a.points < 3 or not (0 < a.lower < a.upper or (a.linear and a.lower < a.upper)):
            raise InputError("--points/--lower/--upper", f"{a.points} points on [{a.lower}, {a.upper}]: "
                             "expected >= 3 points, lower < upper (> 0 unless --linear)")
        scan = LineScan(a.study, a.pulses)
        if a.compare is not None:
            if a.compare not in table:
                raise InputError("--compare", f"{a.compare}: expected one of {', '.join(table)}")
            rows = compare_criteria(scan, table[a.compare], echo=lambda s: print(s, flush=True))
            out = Path(a.out)
            out.mkdir(parents=True, exist_ok=True)
            write_csv(out / f"compare_{a.compare}.csv", rows)
            return 0
        xs = np.linspace(a.lower, a.upper, a.points) if a.linear else np.geomspace(a.lower, a.upper, a.points)
        rows = scan.run(a.param, xs, [table[n] for n in chosen], echo=lambda s: print(s, flush=True))
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    tag = a.param.split(".")[-1]
    for name, r in rows.items():
        write_csv(out / f"{tag}_{name}.csv", r)
    summary = summarise(rows, scan.seconds_per_pulse)
    write_csv(out / f"{tag}_summary.csv", summary)
    meta = {"study": a.study, "param": a.param, "lower": a.lower, "upper": a.upper, "points": a.points,
            "log": not a.linear, "pulses": [p.name for p in scan.pulses], "eps": a.eps, "time_max_eps": a.time_max_eps, "variants": chosen}
    tmp = out / f"{tag}_summary.json.tmp"
    tmp.write_text(json.dumps({"scan": meta, "summary": summary}, indent=1))
    tmp.replace(out / f"{tag}_summary.json")
    for s in summary:
        if s["quantity"] == "objective":
            print(f"{s['variant']:22s} objective TV {s['tv']:.4f} net {s['net']:.4f} TV/net {s['tv_over_net']:.2f} "
                  f"sign changes {s['sign_changes']} max jump {s['max_jump']:.4f} ({s['seconds_per_pulse']:.2f} s/pulse)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
