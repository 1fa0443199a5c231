r"""The passive front against the semiactive front over seeds: each seat's NSGA-II study run once per
seed at an equal trial budget, one worker per study (so a seed's trials do not depend on the
machine's load), two studies side by side; then per seed the analysis of ``seattune pareto``
(:func:`seattune.optimize.compare_fronts`) on the first ``--trials`` trials of each, and over
the seeds the hypervolume's mean and spread, the convergence rule per run, the front-against-front
medians per seed and the verdict those numbers give.

Writes to ``--out``: ``seed-<S>/`` (what ``seattune pareto --out`` writes for that seed: the front
files, ``summary.json``, ``hypervolume_history.csv`` and the figures, so each seed re-analyses
without the journals), ``seeds.csv`` (a row per seed and study), ``comparison.csv`` (a row per
seed: the front-against-front medians), ``summary.json`` and ``fronts_over_seeds.png``.
The committed result (``results/pareto/seeds/``), from the repository root:

    python -m seattune.benchmarks.pareto_seeds --runs /tmp/pareto_seeds --seeds 31,32,33 --trials 720 \
        --run --out results/pareto/seeds

The controller-only study against the passive one (``results/pareto/seeds_controller_only/``):
``--studies studies/pareto_passive.toml studies/pareto_semiactive.toml``, the same seeds and trials.

``--run`` runs the missing studies first (``seattune tune STUDY --seed S --n-trials N --results
RUNS/seed-S``; a study already there resumes); without it only the analysis runs.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_STUDIES = (ROOT / "studies" / "pareto_passive.toml", ROOT / "studies" / "pareto_semiactive_recliner.toml")
SEED_COLUMNS = ("seed", "study", "seat", "trials", "feasible_front_size", "hypervolume", "converged",
                "hypervolume_change_last_3_generations", "converged_since_generation", "complete_generations",
                "rule_first_met_generation", "rule_broken_after_first_met")
COMPARISON_COLUMNS = ("seed", "baseline", "candidate", "median_saving_at_equal_neck_cm",
                      "median_saving_at_equal_neck_percent", "neck_overlap_low", "neck_overlap_high",
                      "median_gain_at_equal_packaging_capping_percent", "median_gain_at_equal_packaging_percent",
                      "packaging_overlap_low_cm", "packaging_overlap_high_cm", "hypervolume_difference")


def run_studies(studies, seeds, trials: int, runs: Path) -> list[dict]:
    """Each seed's studies side by side (one worker each, under ``nice``), one seed after
    another; returns a record per run (seconds, load average before and after)."""
    log = []
    for seed in seeds:
        folder = runs / f"seed-{seed}"
        folder.mkdir(parents=True, exist_ok=True)
        load, t0 = os.getloadavg()[0], time.perf_counter()
        procs = [(s, subprocess.Popen(["nice", sys.executable, "-m", "seattune.cli", "--quiet", "tune", str(s),
                                       "--seed", str(seed), "--n-trials", str(trials), "--results", str(folder)],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))
                 for s in studies]
        for study, p in procs:
            _, err = p.communicate()
            if p.returncode != 0:
                raise RuntimeError(f"seattune tune {study} --seed {seed}: exit status {p.returncode}: {err.strip()[-2000:]}")
        log.append({"seed": seed, "duration_s": round(time.perf_counter() - t0, 1), "load_avg_before": load,
                    "load_avg_after": os.getloadavg()[0]})
        print(json.dumps(log[-1]), flush=True)
    return log


def analyse(studies, seeds, trials, runs: Path, out: Path) -> dict:
    """Per seed ``compare_fronts`` on the first ``trials`` trials (one number, or one per study;
    written to ``out/seed-S``), then the table, the summary and the figure over the seeds."""
    from seattune import _io
    from seattune.optimize import compare_fronts

    per_seed = {}
    for i, seed in enumerate(seeds):
        fc = compare_fronts([str(s) for s in studies], results_dir=runs / f"seed-{seed}", max_trials=trials,
                            paper_designs=(i == 0))  # the paper's designs do not depend on the seed
        wanted = dict(zip(fc.studies, trials if isinstance(trials, tuple) else [trials] * len(fc.studies)))
        # a study that did not run up to its budget would make the comparison other than stated (a
        # failed trial, e.g. one stopped by a signal, spends its number as in Optuna's n_trials)
        reached = {name: (st.history[-1]["trials"] if st.history else 0) for name, st in fc.studies.items()}
        short = {name: k for name, k in reached.items() if k < wanted[name]}
        if short:
            raise SystemExit(f"{runs / f'seed-{seed}'}: " + ", ".join(
                f"{n} ran to trial {k}, expected {wanted[n]}" for n, k in short.items())
                + " (run it with --run, or lower --trials)")
        fc.write(out / f"seed-{seed}")
        per_seed[seed] = fc
    rows = [{"seed": seed, "study": name, "seat": s.seat, "trials": s.trials, "feasible_front_size": len(s.front),
             "hypervolume": s.hypervolume, "converged": s.convergence.converged,
             "hypervolume_change_last_3_generations": s.convergence.change,
             "converged_since_generation": s.convergence.since_generation,
             "complete_generations": s.convergence.complete_generations,
             **rule_history([h["hypervolume"] for h in s.history if h["trials"] == h["generation"] * s.generation_size])}
            for seed, fc in per_seed.items() for name, s in fc.studies.items()]
    comparisons = [_comparison_row(seed, fc) for seed, fc in per_seed.items()]
    _io.write_csv(out / "seeds.csv", list(SEED_COLUMNS), [[r[c] for c in SEED_COLUMNS] for r in rows])
    _io.write_csv(out / "comparison.csv", list(COMPARISON_COLUMNS), [[r[c] for c in COMPARISON_COLUMNS] for r in comparisons])
    summary = summarise(rows, comparisons, trials)
    first = per_seed[seeds[0]]
    summary["paper_designs"] = {k: list(p.values) for k, p in first.paper_designs.items()}
    summary["paper_designs_feasible"] = {k: bool(p.feasibility["feasible"]) for k, p in first.paper_designs.items()}
    _io.write_json(out / "summary.json", summary)
    _io.save_figure(figure(per_seed, summary), out / "fronts_over_seeds.png", dpi=120)
    return summary


def rule_history(history) -> dict:
    """When the convergence rule of :mod:`seattune.optimize.pareto` (growth below its tolerance
    over its window of generations) first held, and whether the hypervolume grew by more than
    that again afterwards: a rule that is met and then broken was met too early."""
    from seattune.optimize.pareto import CONVERGENCE_TOLERANCE, CONVERGENCE_WINDOW

    h = list(history)
    holds = [(h[i] - h[i - CONVERGENCE_WINDOW]) / h[i] < CONVERGENCE_TOLERANCE if h[i] > 0 else False
             for i in range(CONVERGENCE_WINDOW, len(h))]
    first = next((i for i, ok in enumerate(holds) if ok), None)
    return {"rule_first_met_generation": None if first is None else first + CONVERGENCE_WINDOW + 1,
            "rule_broken_after_first_met": None if first is None else not all(holds[first:])}


def _comparison_row(seed, fc) -> dict:
    c = fc.comparison
    a, b = c["at_equal_first"], c["at_equal_second"]

    def med(part, key):
        return part["median"][key] if part["median"] else None

    hv = {s.seat: s.hypervolume for s in fc.studies.values()}
    return {"seed": seed, "baseline": c["baseline"], "candidate": c["candidate"],
            "median_saving_at_equal_neck_cm": med(a, "improvement_median"),
            "median_saving_at_equal_neck_percent": med(a, "improvement_percent"),
            "neck_overlap_low": a["overlap"][0] if a["overlap"] else None,
            "neck_overlap_high": a["overlap"][1] if a["overlap"] else None,
            "median_gain_at_equal_packaging_capping_percent": med(b, "improvement_median"),
            "median_gain_at_equal_packaging_percent": med(b, "improvement_percent"),
            "packaging_overlap_low_cm": b["overlap"][0] if b["overlap"] else None,
            "packaging_overlap_high_cm": b["overlap"][1] if b["overlap"] else None,
            "hypervolume_difference": hv.get("semiactive", float("nan")) - hv.get("passive", float("nan"))}


def _spread(xs) -> dict:
    xs = [float(x) for x in xs if x is not None]
    if not xs:
        return {"n": 0}
    return {"n": len(xs), "mean": statistics.fmean(xs), "std": statistics.stdev(xs) if len(xs) > 1 else 0.0,
            "median": statistics.median(xs), "min": min(xs), "max": max(xs)}


def summarise(rows: list[dict], comparisons: list[dict], trials: int) -> dict:
    """Per study the hypervolume over seeds (mean, sample standard deviation, median, range) and
    how many runs meet the convergence rule; per seed pair the differences; and the verdict:
    the semiactive front is called better (worse) only if its hypervolume is higher (lower) on
    every seed and the mean difference exceeds the sum of the two studies' standard deviations;
    otherwise the seeds do not separate the seats."""
    studies = {}
    for r in rows:
        s = studies.setdefault(r["study"], {"seat": r["seat"], "seeds": [], "hypervolume": [], "converged": 0,
                                            "rule_broken_after_first_met": 0})
        s["seeds"].append(r["seed"])
        s["hypervolume"].append(r["hypervolume"])
        s["converged"] += bool(r["converged"])
        s["rule_broken_after_first_met"] += bool(r.get("rule_broken_after_first_met"))
    for s in studies.values():
        s["hypervolume_over_seeds"] = _spread(s.pop("hypervolume"))
    diff = [c["hypervolume_difference"] for c in comparisons]
    by_seat = {s["seat"]: s for s in studies.values()}
    verdict = "no verdict: a passive and a semiactive study are needed"
    if {"passive", "semiactive"} <= set(by_seat):
        p, q = by_seat["passive"]["hypervolume_over_seeds"], by_seat["semiactive"]["hypervolume_over_seeds"]
        gap, noise = q["mean"] - p["mean"], p["std"] + q["std"]
        if all(d > 0 for d in diff) and gap > noise:
            verdict = "semiactive better"
        elif all(d < 0 for d in diff) and -gap > noise:
            verdict = "passive better"
        else:
            verdict = "not separated by the seeds"
        verdict = (f"{verdict}: semiactive hypervolume {q['mean']:.1f} +/- {q['std']:.1f} against passive "
                   f"{p['mean']:.1f} +/- {p['std']:.1f} (mean +/- standard deviation over {len(diff)} seeds, "
                   f"{_budget_words(trials)}); semiactive higher on {sum(d > 0 for d in diff)} of {len(diff)} seeds")
    return {"trials_per_study": trials, "studies": studies,
            "hypervolume_difference_semiactive_minus_passive": _spread(diff),
            "median_saving_at_equal_neck_cm": _spread(c["median_saving_at_equal_neck_cm"] for c in comparisons),
            "median_gain_at_equal_packaging_capping_percent":
                _spread(c["median_gain_at_equal_packaging_capping_percent"] for c in comparisons),
            "verdict_rule": summarise.__doc__.split("the verdict:")[1].strip().replace("\n    ", " "),
            "verdict": verdict}


def _budget_words(trials) -> str:
    return f"{trials} trials each" if isinstance(trials, int) else f"{trials[0]} passive, {trials[1]} semiactive trials"


def figure(per_seed: dict, summary: dict):
    """Left: every seed's feasible front of each seat as an attainment staircase (passive blue,
    semiactive orange, one line style per seed), the paper's designs as markers. Right: the
    hypervolume per generation, the same lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from seattune.optimize.front_plots import objective_axis_label

    colours = {"passive": "tab:blue", "semiactive": "tab:orange"}
    styles = ["-", "--", ":", "-."]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11.5, 4.6))
    any_fc = next(iter(per_seed.values()))
    names, directions = list(any_fc.objectives), list(any_fc.directions)
    for k, (seed, fc) in enumerate(per_seed.items()):
        for s in fc.studies.values():
            P = np.array(sorted(t.values for t in s.front))
            if len(P):
                ax.step(P[:, 0], P[:, 1], where="post", color=colours.get(s.seat, "k"), ls=styles[k % 4], lw=1.2,
                        label=f"{s.seat}, seed {seed}")
            h = [g["hypervolume"] for g in s.history]
            bx.plot(range(1, len(h) + 1), h, color=colours.get(s.seat, "k"), ls=styles[k % 4], lw=1.2,
                    label=f"{s.seat}, seed {seed}")
    for label, point in any_fc.paper_designs.items():
        feasible = point.feasibility["feasible"]
        ax.plot(*point.values, "s" if "passive" in label else "D", mfc="k" if feasible else "none", mec="k",
                label=label + ("" if feasible else " (infeasible)"))
    ax.set_xlabel(objective_axis_label(names[0], directions[0]))
    ax.set_ylabel(objective_axis_label(names[1], directions[1]))
    ax.set_title("feasible fronts per seed", fontsize=10)
    ax.legend(fontsize=7, ncol=2)
    bx.set_xlabel(f"generation ({any_fc.studies[next(iter(any_fc.studies))].generation_size} trials)")
    bx.set_ylabel("hypervolume (% of capping x cm, fixed reference)")
    bx.set_title(summary["verdict"].split(":")[0], fontsize=10)
    bx.legend(fontsize=7, ncol=2)
    t = summary["trials_per_study"]
    budget = f"{t} trials per study and seed" if isinstance(t, int) else f"{t[0]} passive and {t[1]} semiactive trials a seed"
    pair = " against ".join(any_fc.studies)  # the study names say what each seat may change
    fig.suptitle(f"{pair}, {budget}, 1 worker each", fontsize=10)
    fig.tight_layout()
    return fig


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--studies", nargs=2, type=Path, default=list(DEFAULT_STUDIES),
                    help="the passive and the semiactive study files")
    ap.add_argument("--seeds", default="31,32,33", help="comma-separated sampler seeds")
    ap.add_argument("--trials", default="720",
                    help="trials per study and seed (equal budgets), or 'P,S': the passive and the semiactive "
                         "study's (a check of the verdict with more trials for one seat)")
    ap.add_argument("--runs", type=Path, required=True, help="folder of the runs' journals, one seed-<S> folder a seed")
    ap.add_argument("--run", action="store_true", help="run (or resume) the studies first")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    try:
        seeds = [int(s) for s in args.seeds.split(",")]
    except ValueError:
        raise SystemExit(f"--seeds {args.seeds!r}: expected comma-separated whole numbers") from None
    try:
        trials = [int(t) for t in args.trials.split(",")]
        assert len(trials) in (1, 2) and min(trials) >= 1
    except (ValueError, AssertionError):
        raise SystemExit(f"--trials {args.trials!r}: expected N or P,S (whole numbers >= 1)") from None
    trials = trials[0] if len(trials) == 1 else tuple(trials)
    if args.run:
        if not isinstance(trials, int):
            raise SystemExit("--run takes one --trials N (both studies)")
        run_studies(args.studies, seeds, trials, args.runs)
    from seattune.errors import InputError

    try:
        summary = analyse(args.studies, seeds, trials, args.runs, args.out)
    except InputError as exc:  # a missing storage, a bad study file: one line
        raise SystemExit(f"error: {exc}") from None
    print(json.dumps({k: summary[k] for k in ("studies", "hypervolume_difference_semiactive_minus_passive",
                                              "verdict")}, indent=2))


if __name__ == "__main__":
    main()
