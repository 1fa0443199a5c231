r"""Is the smooth objective faithful to the exact one? Line scans of both through the paper's design.

For a study (default: studies/quickstart.toml) at the paper's design, on a pulse set
(``--pulses``, replacing the study's): along one variable (``--param``, log-spaced from
``--lower`` to ``--upper``, ``--points`` points; the others at the paper's design), the exact
objective (the evaluation model) and the smooth objective that ``tune --gradient-from smooth``
minimises at each smoothing width of ``--eps`` (its windows and HrCt from the exact run at the
paper's design, as the gradient path builds it). Writes ``<out>/<tag>.csv`` (one row per point)
and ``<out>/<tag>_summary.json``: per eps the largest |smooth - exact| over the line as a
fraction of the exact objective's range over the line, the same after removing the offset at
the paper's design (what the gradient sees), and the smooth objective's total variation over
its net change (1 for a monotone line). Run (results/gradient/README.md):

    python -m seattune.benchmarks.smooth_line_scan --param control.Kv --lower 100 --upper 628 \\
        --out results/gradient/line_scans --tag kv
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np


def total_variation_ratio(f) -> float:
    f = np.asarray(f, dtype=float)
    net = abs(f[-1] - f[0])
    return float(np.sum(np.abs(np.diff(f))) / net) if net > 0 else float("inf")


def summarise(exact, smooth, i0: int) -> dict:
    """Faithfulness of ``smooth`` to ``exact`` along one line (``i0``: the point nearest the start)."""
    exact, smooth = np.asarray(exact), np.asarray(smooth)
    rng = float(exact.max() - exact.min())
    err = np.abs(smooth - exact)
    shifted = np.abs(smooth - (smooth[i0] - exact[i0]) - exact)
    return {"exact_range": rng, "max_abs_error": float(err.max()), "max_error_over_range": float(err.max() / rng),
            "max_error_over_range_offset_removed": float(shifted.max() / rng),
            "smooth_tv_over_net": total_variation_ratio(smooth), "exact_tv_over_net": total_variation_ratio(exact)}


def main(argv=None):
    from seattune.benchmarks.ad_check import study_on
    from seattune.optimize._runner import paper_design
    from seattune.optimize.problem import TuningProblem
    from seattune.optimize.smooth_objective import build_smooth_objective

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", default=str(Path(__file__).resolve().parents[1] / "studies" / "quickstart.toml"))
    ap.add_argument("--pulses", default="SN16,TR24")
    ap.add_argument("--param", required=True)
    ap.add_argument("--lower", type=float, required=True)
    ap.add_argument("--upper", type=float, required=True)
    ap.add_argument("--points", type=int, default=21)
    ap.add_argument("--eps", default="0.3,0.1,0.03,0.01")
    ap.add_argument("--no-jit", action="store_true")
    ap.add_argument("--out", required=True)
    ap.add_argument("--tag", required=True)
    a = ap.parse_args(argv)
    study = study_on(a.study, a.pulses)
    problem = TuningProblem(study)
    design = paper_design(study)
    names = [v.name for v in study.variables]
    j = names.index(a.param)
    var = study.variables[j]
    x0 = np.array([v.to_internal(min(max(design[v.name], v.lower), v.upper)) for v in study.variables])
    sign = -1.0 if study.objectives[0].direction == "maximize" else 1.0
    t0 = time.perf_counter()
    obj = build_smooth_objective(problem, x0, 0.1, jit=not a.no_jit)
    build_s = time.perf_counter() - t0
    values = np.geomspace(a.lower, a.upper, a.points)
    i0 = int(np.argmin(np.abs(np.log(values / design[a.param]))))
    eps_list = [float(e) for e in a.eps.split(",")]
    rows = []
    for value in values:
        x = x0.copy()
        x[j] = var.to_internal(value)
        exact = problem.evaluate({**design, a.param: float(value)}).values[0]
        smooth = [sign * obj.value(x, eps) for eps in eps_list]  # the objective's own sign (maximised)
        rows.append([float(value), exact, *smooth])
        print(f"{a.param} {value:.6g}: exact {exact:.6f} smooth " + " ".join(f"{s:.6f}" for s in smooth), flush=True)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / f"{a.tag}.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([a.param, "exact", *[f"smooth_eps_{e:g}" for e in eps_list]])
        w.writerows(rows)
    arr = np.array(rows)
    summary = {"study": Path(a.study).name, "pulses": a.pulses, "param": a.param, "points": a.points,
               "paper_value": design[a.param], "build_s": build_s,
               "levels": {f"{e:g}": summarise(arr[:, 1], arr[:, 2 + k], i0) for k, e in enumerate(eps_list)}}
    (out / f"{a.tag}_summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    for e, s in summary["levels"].items():
        print(f"eps {e}: max |smooth - exact| / exact range {s['max_error_over_range']:.4f} "
              f"(offset removed {s['max_error_over_range_offset_removed']:.4f}); TV/net smooth "
              f"{s['smooth_tv_over_net']:.3f}, exact {s['exact_tv_over_net']:.3f}")


if __name__ == "__main__":
    main()
