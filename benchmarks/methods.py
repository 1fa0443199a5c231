"""Best feasible value against wall time: TPE, CMA-ES, gradient and hybrid on one study.

Each method runs in a fresh process (so none inherits another's compiled model), on the same
machine, for the same wall-clock budget, on a journal of its own (``--out``/<method>-<seed>/),
from the study's start (the paper's parameters as trial 0 for the black-box methods and the
gradient path's start):

* ``tpe``, ``cmaes``: the study with that sampler, ``--n-jobs`` worker processes, until the budget.
* ``gradient``: the trust region on the exact model (``run_trust_region``, gradients by central
  differences, the pulses over ``--n-jobs`` processes) from the paper's parameters until the
  budget; iterations without limit. It is deterministic: its seed changes nothing.
* ``hybrid``: TPE for half the budget, then the trust region from the best feasible trial.
* ``smooth``, ``ipopt``: SLSQP or IPOPT on the smooth model's AD gradient (``run_gradient``,
  the default schedule, 20 iterations a level); the build of the smooth objective counts.

The curve of a method is the best feasible exact objective over its completed trials (every
exact evaluation: the trust region's probes too) by the time each completed, counted from the
method's start. ``table.csv`` gives each run's best feasible value at 1, 3 and 10 minutes and
the per-method minimum, median and maximum over the seeds. Each run records the machine's load
average while it ran (other work on the machine slows a run: compare n_trials too). Run (the
committed result, two runs side by side with one worker each):

    python -m seattune.benchmarks.methods --budget-s 600 --n-jobs 1 --seeds 11 --methods tpe,cmaes,hybrid,gradient &
    python -m seattune.benchmarks.methods --budget-s 600 --n-jobs 1 --seeds 12,13 --methods tpe,cmaes,hybrid
    python -m seattune.benchmarks.methods --summary-only --budget-s 600 --n-jobs 1
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

METHODS = ("tpe", "cmaes", "gradient", "hybrid", "smooth", "ipopt")
TABLE_MINUTES = (1, 3, 10)
DEFAULT_STUDY = Path(__file__).resolve().parents[1] / "studies" / "semiactive_controller.toml"


def run_one(study_file: str, method: str, seed: int, budget_s: float, out: Path, n_jobs: int) -> dict:
    import optuna

    from seattune import _input
    from seattune.optimize._runner import run_study
    from seattune.optimize.gradient import run_gradient
    from seattune.optimize.study import load_study
    from seattune.optimize.trust_region import run_trust_region

    folder = out / f"{method}-{seed}"
    folder.mkdir(parents=True, exist_ok=True)
    journal = folder / "journal.log"
    for f in folder.glob("journal.log*"):
        f.unlink()
    url = str(journal)
    # a study file of the method's own (the worker processes load the study from its file)
    base = load_study(study_file)  # checked (and bounded) before its text is copied
    text = _input.read_text(study_file, "study file")
    text = re.sub(r'(?m)^name = "' + re.escape(base.name) + '"', f'name = "bench-{method}-{seed}"', text, count=1)
    text = re.sub(r"(?m)^seed = \d+", f"seed = {seed}", text, count=1)
    text = re.sub(r"(?m)^n_trials = \d+", "n_trials = 1000000", text, count=1)
    if method == "cmaes":
        text = re.sub(r"(?s)\[method\].*?(?=\n\[)", '[method]\nname = "cmaes"\n', text, count=1)
    study_path = folder / "study.toml"
    study_path.write_text(text)
    study = load_study(study_path)
    assert study.name == f"bench-{method}-{seed}" and study.seed == seed
    assert study.method == ("cmaes" if method == "cmaes" else base.method)
    t0 = time.time()
    log = []
    echo = lambda line: (log.append(f"{time.time() - t0:7.1f} s {line}"), print(log[-1], flush=True))
    if method in ("tpe", "cmaes"):
        run_study(study, storage_url=url, timeout_s=budget_s, n_jobs=n_jobs, progress=False)
    elif method == "gradient":
        run_trust_region(study, storage_url=url, n_jobs=n_jobs, max_iterations=10**6, timeout_s=budget_s, echo=echo)
    elif method in ("smooth", "ipopt"):
        run_gradient(study, storage_url=url, timeout_s=budget_s, echo=echo,
                     solver="ipopt" if method == "ipopt" else "slsqp")
    else:
        run_study(study, storage_url=url, timeout_s=budget_s / 2, n_jobs=n_jobs, progress=False)
        run_trust_region(study, storage_url=url, hybrid=True, n_jobs=n_jobs, max_iterations=10**6,
                         timeout_s=budget_s - (time.time() - t0), echo=echo)
    wall = time.time() - t0
    load = os.getloadavg()
    st = optuna.load_study(study_name=study.name, storage=optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(url)))
    sign = 1 if st.direction == optuna.study.StudyDirection.MINIMIZE else -1
    points, best = [], None
    trials = sorted((t for t in st.trials if t.state == optuna.trial.TrialState.COMPLETE),
                    key=lambda t: t.datetime_complete)
    for t in trials:
        if t.user_attrs.get("feasible") and (best is None or sign * t.value < sign * best):
            best = t.value
        points.append({"t_s": t.datetime_complete.timestamp() - t0, "value": t.value,
                       "feasible": bool(t.user_attrs.get("feasible")), "best_feasible": best,
                       "origin": t.user_attrs.get("origin", "")})
    return {"method": method, "seed": seed, "budget_s": budget_s, "wall_s": wall, "n_trials": len(trials),
            "n_jobs": n_jobs, "load_average_1_5_15_min": list(load), "best_feasible": best, "trials": points,
            "log": log}


def best_at(result: dict, t_s: float):
    """The run's best feasible value among the trials completed by ``t_s`` (None: none yet)."""
    best = None
    for p in result["trials"]:
        if p["t_s"] <= t_s and p["best_feasible"] is not None:
            best = p["best_feasible"]
    return best


def table(results: list[dict]) -> tuple[list[str], list[list]]:
    """Rows: each run's best feasible value at :data:`TABLE_MINUTES`, then per method the
    minimum, median and maximum over its seeds (blank where no feasible trial yet)."""
    import numpy as np

    header = ["method", "seed", "n_trials", *[f"best_at_{m}_min" for m in TABLE_MINUTES]]
    rows = []
    for r in results:
        rows.append([r["method"], r["seed"], r["n_trials"], *[best_at(r, 60.0 * m) for m in TABLE_MINUTES]])
    for method in METHODS:
        runs = [r for r in results if r["method"] == method]
        if len(runs) > 1:
            for stat, fn in (("min", np.min), ("median", np.median), ("max", np.max)):
                cells = []
                for m in TABLE_MINUTES:
                    vals = [best_at(r, 60.0 * m) for r in runs]
                    cells.append(float(fn(vals)) if all(v is not None for v in vals) else None)
                rows.append([method, stat, "", *cells])
    return header, rows


def plot(results: list[dict], path: Path, title: str, objective: str = "objective") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from seattune import _io

    fig, ax = plt.subplots(figsize=(8, 5))
    colours = dict(zip(METHODS, ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")))
    for r in results:
        pts = [(p["t_s"], p["best_feasible"]) for p in r["trials"] if p["best_feasible"] is not None]
        if not pts:
            last = r["trials"][-1] if r["trials"] else None
            what = f", its result {last['value']:.4f} infeasible" if last else ""
            ax.plot([], [], color=colours[r["method"]], label=f"{r['method']} seed {r['seed']}: no feasible trial{what}")
            continue
        t, v = zip(*pts)
        ax.step([*t, r["wall_s"]], [*v, v[-1]], where="post", color=colours[r["method"]],
                label=f"{r['method']} seed {r['seed']} ({r['n_trials']} trials, best {v[-1]:.4f})")
        ax.plot(t, v, ".", color=colours[r["method"]], ms=3)
    ax.set_xlabel("wall time (s)")
    ax.set_ylabel(f"best feasible objective ({objective})")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    _io.save_figure(fig, path, dpi=110)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", default=str(DEFAULT_STUDY))
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--seeds", default="11")
    ap.add_argument("--budget-s", type=float, default=180.0)
    ap.add_argument("--n-jobs", type=int, default=2)
    ap.add_argument("--out", default="results/bench/methods")
    ap.add_argument("--summary-only", action="store_true",
                    help="Only gather the runs already in --out into summary.json, table.csv and the figure.")
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)  # method:seed, run in this process
    a = ap.parse_args(argv)
    out = Path(a.out)
    if a.one:
        method, seed = a.one.split(":")
        r = run_one(a.study, method, int(seed), a.budget_s, out, a.n_jobs)
        (out / f"{method}-{seed}" / "result.json").write_text(json.dumps(r, indent=1))
        return
    results = []
    for seed in [] if a.summary_only else [int(s) for s in a.seeds.split(",")]:
        for method in a.methods.split(","):
            subprocess.run([sys.executable, "-m", "seattune.benchmarks.methods", "--study", a.study, "--budget-s",
                            str(a.budget_s), "--n-jobs", str(a.n_jobs), "--out", str(out), "--one",
                            f"{method}:{seed}"], check=True)
    for f in sorted(out.glob("*-*/result.json")):  # every run in --out, this call's and earlier ones
        r = json.loads(f.read_text())
        if r["budget_s"] == a.budget_s:
            results.append(r)
    if not results:  # never overwrite a folder's summary with an empty one
        found = sorted({json.loads(f.read_text())["budget_s"] for f in out.glob("*-*/result.json")})
        sys.exit(f"error: --out {out}: no runs with --budget-s {a.budget_s:g} (runs there: "
                 + (", ".join(f"{b:g} s" for b in found) if found else "none") + "); nothing written")
    results.sort(key=lambda r: (METHODS.index(r["method"]), r["seed"]))
    keys = ("method", "seed", "budget_s", "wall_s", "n_trials", "n_jobs", "load_average_1_5_15_min", "best_feasible")
    (out / "summary.json").write_text(json.dumps([{k: r.get(k) for k in keys} for r in results], indent=1))
    from seattune import _io

    header, rows = table(results)
    _io.write_csv(out / "table.csv", header, rows)
    for row in [header, *rows]:
        print("  ".join(f"{c:.4f}" if isinstance(c, float) else str(c) for c in row))
    from seattune.optimize.study import load_study

    plot(results, out / "best_feasible_vs_time.png",
         f"{Path(a.study).name}: best feasible value against wall time, {a.budget_s:g} s per run, "
         f"{a.n_jobs} worker process{'es' if a.n_jobs > 1 else ''} per run", load_study(a.study).objectives[0].kind)


if __name__ == "__main__":
    main()
