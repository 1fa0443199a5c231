"""Is the smooth gradient useful? From random feasible starts, does a step along it improve the
EXACT objective?

For a study (default: studies/quickstart.toml) on a pulse set (``--pulses``, replacing the
study's): ``--starts`` random designs, uniform in the unit box (seeded), kept where the exact
model meets the constraints; at each, the smooth objective's AD gradient at ``--eps`` and a
backtracking line search along its negative (unit box, normalised, clipped to the bounds):
steps of 0.1, 0.03, 0.01, 0.003 of the box until the exact objective improves feasibly
(``optimize.gradient.better``). The smooth objective is built once, with the windows and HrCt
of the exact run at the paper's design (a per-start build costs a build per start).

Two controls at each start, with the same line search (exact runs only, no gradient): the
opposite direction (uphill along the smooth gradient) and a random unit direction (its own
seeded generator). A gradient that points where the seat gets better improves from more starts
than either; on a rough exact objective any direction may improve at some step. Run:

    python -m seattune.benchmarks.useful_check --pulses SN16,TR24 --starts 20 --out results/gradient/useful_2pulses.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

STEPS = (0.1, 0.03, 0.01, 0.003)


def main(argv=None):
    from seattune.benchmarks.ad_check import study_on
    from seattune.optimize._runner import paper_design
    from seattune.optimize.gradient import UnitBox, better, violation
    from seattune.optimize.problem import TuningProblem
    from seattune.optimize.smooth_objective import build_smooth_objective

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", default=str(Path(__file__).resolve().parents[1] / "studies" / "quickstart.toml"))
    ap.add_argument("--pulses", default="SN16,TR24")
    ap.add_argument("--starts", type=int, default=20)
    ap.add_argument("--eps", type=float, default=0.1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-jit", action="store_true")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    study = study_on(a.study, a.pulses)
    problem = TuningProblem(study)
    box = UnitBox(study)
    sign = -1.0 if study.objectives[0].direction == "maximize" else 1.0
    x_paper = box.lo + box.span * box.unit(paper_design(study))
    obj = build_smooth_objective(problem, x_paper, a.eps, jit=not a.no_jit)

    def merit(u):
        ev = problem.evaluate(box.design(u))
        return (violation(problem, ev.constraints), sign * ev.values[0])

    rng = np.random.default_rng(a.seed)
    rng_direction = np.random.default_rng(a.seed + 1)

    def line_search(u, d, m0):
        for s in STEPS:
            m1 = merit(np.clip(u + s * d, 0.0, 1.0))
            if better(m1, m0):
                return True, s, m1
        return False, None, m1

    rows, tried = [], 0
    while len(rows) < a.starts and tried < 20 * a.starts:
        tried += 1
        u = rng.uniform(size=box.span.size)
        m0 = merit(u)
        if m0[0] > 0:
            continue
        t0 = time.perf_counter()
        _, dJ = obj.gradient(box.lo + box.span * u, a.eps)
        g = dJ * box.span
        d = -g / np.linalg.norm(g)
        improved, step, m1 = line_search(u, d, m0)
        seconds = time.perf_counter() - t0
        r = rng_direction.standard_normal(box.span.size)
        up, _, _ = line_search(u, -d, m0)
        rand, _, _ = line_search(u, r / np.linalg.norm(r), m0)
        rows.append({"start_unit_box": list(u), "exact_start": sign * m0[1], "improved": improved, "step": step,
                     "exact_after": sign * m1[1], "violation_after": m1[0], "seconds": seconds,
                     "uphill_improved": up, "random_improved": rand})
        print(f"start {len(rows)}: exact {sign * m0[1]:.6f} -> {sign * m1[1]:.6f} (violation {m1[0]:.3g}) "
              f"{'improved at step ' + str(step) if improved else 'not improved'}; controls: uphill "
              f"{'improved' if up else 'not'}, random {'improved' if rand else 'not'}", flush=True)
    n = sum(r["improved"] for r in rows)
    n_up = sum(r["uphill_improved"] for r in rows)
    n_rand = sum(r["random_improved"] for r in rows)
    print(f"improved the exact objective from {n} of {len(rows)} feasible starts ({tried} drawn); controls with the "
          f"same line search: uphill {n_up}, a random direction {n_rand}")
    if a.out:
        Path(a.out).write_text(json.dumps({"study": Path(a.study).name, "pulses": a.pulses, "eps": a.eps,
                                           "seed": a.seed, "improved": n, "uphill_improved": n_up,
                                           "random_improved": n_rand, "starts": len(rows), "drawn": tried,
                                           "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
