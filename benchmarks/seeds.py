"""The main job over seeds: ``seattune tune studies/quickstart.toml`` for seeds 1..10, with 1 and
2 workers, each run a fresh process on a fresh results folder (``--seed``, ``--results``).

Per run: the best feasible objective and its weighted Euro NCAP score, the paper's design's
objective (trial 0; it is infeasible: 12.06 cm stroke against 12 cm), whether any feasible design
beats the paper's, the command's wall time and the machine's 1-minute load average before and
after (the machine is shared: a loaded run is slower, never different in its trials for 1 worker;
with 2 workers the order in which trials finish, and so what each sampler sees, depends on timing).
Runs go one after another under ``nice``. Writes ``seeds.csv``, ``summary.json`` (median and range
per worker count) and ``seeds.png`` to ``--out``. The committed result
(``results/quickstart_seeds/``):

    python -m seattune.benchmarks.seeds --out results/quickstart_seeds

``--summary-only`` rebuilds the summary and the figure from ``seeds.csv``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DEFAULT_STUDY = Path(__file__).resolve().parents[1] / "studies" / "quickstart.toml"
COLUMNS = ("seed", "n_jobs", "best_objective", "best_weighted_score", "paper_objective", "paper_feasible",
           "feasible", "better", "improvement_percent", "n_trials", "n_feasible", "duration_s",
           "load_avg_before", "load_avg_after")


def run_one(study_file: Path, seed: int, n_jobs: int, extra: list[str], keep: Path | None = None) -> dict:
    """One ``seattune tune`` on a fresh results folder; the row of :data:`COLUMNS`."""
    import optuna

    from seattune.optimize._runner import open_storage
    from seattune.optimize.report import paper_trial
    from seattune.optimize.study import load_study

    study = load_study(study_file)
    with tempfile.TemporaryDirectory(prefix="seattune-seeds-") as tmp:
        cmd = ["nice", sys.executable, "-m", "seattune.cli", "--quiet", "tune", str(study_file), "--seed", str(seed),
               "--n-jobs", str(n_jobs), "--results", tmp, *extra]
        load_before = os.getloadavg()[0]
        t = time.perf_counter()
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)}: exit status {done.returncode}: {done.stderr.strip()[-2000:]}")
        duration = time.perf_counter() - t
        load_after = os.getloadavg()[0]
        journal = Path(tmp) / study.name / "journal.log"
        if keep is not None:  # each run's trials, for a look at what the study spent them on
            keep.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(journal, keep / f"seed{seed}-jobs{n_jobs}.log")
        storage = open_storage(str(journal), heartbeat=False)
        trials = optuna.load_study(study_name=study.name, storage=storage).get_trials(deepcopy=False)
    done = [tr for tr in trials if tr.values is not None]
    feasible = [tr for tr in done if tr.user_attrs.get("feasible")]
    paper = paper_trial(done)
    best = max(feasible, key=lambda tr: tr.values[0]) if feasible else None
    paper_value = paper.values[0] if paper is not None else float("nan")
    better = best is not None and best.values[0] > paper_value
    return {"seed": seed, "n_jobs": n_jobs,
            "best_objective": best.values[0] if best else "", "best_weighted_score":
            best.user_attrs.get("weighted_score", "") if best else "", "paper_objective": paper_value,
            "paper_feasible": bool(paper and paper.user_attrs.get("feasible")), "feasible": best is not None,
            "better": better, "improvement_percent": 100 * (best.values[0] / paper_value - 1) if best else "",
            "n_trials": len(done), "n_feasible": len(feasible), "duration_s": round(duration, 1),
            "load_avg_before": load_before, "load_avg_after": load_after}


def read_rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def summarise(rows: list[dict]) -> dict:
    """Per worker count: runs, how many beat the paper's design feasibly, median and range of the
    best feasible objective, of the improvement over the paper's and of the duration."""
    out = {}
    for n_jobs in sorted({int(r["n_jobs"]) for r in rows}):
        mine = [r for r in rows if int(r["n_jobs"]) == n_jobs]
        best = [float(r["best_objective"]) for r in mine if r["best_objective"] not in ("", None)]
        gain = [float(r["improvement_percent"]) for r in mine if r["improvement_percent"] not in ("", None)]
        dur = [float(r["duration_s"]) for r in mine]

        def spread(xs):
            return {"median": statistics.median(xs), "min": min(xs), "max": max(xs)} if xs else None

        out[str(n_jobs)] = {"runs": len(mine), "better": sum(str(r["better"]) == "True" for r in mine),
                            "best_objective": spread(best), "improvement_percent": spread(gain),
                            "duration_s": spread(dur), "paper_objective": float(mine[0]["paper_objective"])}
    return out


def figure(rows: list[dict], path: Path) -> None:
    """Best feasible objective per seed, one marker per worker count, the paper's design's line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for n_jobs, marker in ((1, "o"), (2, "s")):
        mine = [r for r in rows if int(r["n_jobs"]) == n_jobs and r["best_objective"] not in ("", None)]
        if mine:
            ax.plot([int(r["seed"]) + (0.1 if n_jobs == 2 else -0.1) for r in mine],
                    [float(r["best_objective"]) for r in mine], marker, label=f"{n_jobs} worker{'s' * (n_jobs > 1)}")
    paper = float(rows[0]["paper_objective"])
    ax.axhline(paper, color="k", ls="--", lw=1, label=f"paper's design {paper:.4f} (infeasible)")
    ax.set_xlabel("seed")
    ax.set_ylabel("best feasible objective")
    ax.set_xticks(sorted({int(r["seed"]) for r in rows}))
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=3, fontsize=8, frameon=False)
    trials = sorted({int(r["n_trials"]) for r in rows})
    ax.set_title(f"seattune tune studies/quickstart.toml ({'/'.join(map(str, trials))} trials), per seed", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write(rows: list[dict], out: Path) -> None:
    from seattune import _io

    out.mkdir(parents=True, exist_ok=True)
    with open(out / "seeds.csv.tmp", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    os.replace(out / "seeds.csv.tmp", out / "seeds.csv")
    _io.write_text(out / "summary.json", json.dumps(summarise(rows), indent=2) + "\n")
    figure(rows, out / "seeds.png")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--study", type=Path, default=DEFAULT_STUDY)
    ap.add_argument("--seeds", default="1-10", help="e.g. 1-10 or 1,2,5")
    ap.add_argument("--n-jobs", default="1,2", help="worker counts, comma-separated")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--summary-only", action="store_true")
    ap.add_argument("--tune-args", default="", help="further `seattune tune` options, space-separated")
    ap.add_argument("--resume", action="store_true",
                    help="keep the runs already in --out/seeds.csv and run only the missing ones")
    ap.add_argument("--keep-journals", type=Path, default=None, help="copy each run's journal file here")
    args = ap.parse_args(argv)
    if args.summary_only:
        rows = read_rows(args.out / "seeds.csv")
    else:
        lo, _, hi = args.seeds.partition("-")
        seeds = list(range(int(lo), int(hi) + 1)) if hi else [int(s) for s in args.seeds.split(",")]
        rows = read_rows(args.out / "seeds.csv") if args.resume and (args.out / "seeds.csv").exists() else []
        done = {(int(r["seed"]), int(r["n_jobs"])) for r in rows}
        for seed in seeds:  # one after another: the machine is shared
            for n_jobs in (int(j) for j in args.n_jobs.split(",")):
                if (seed, n_jobs) in done:
                    continue
                row = run_one(args.study, seed, n_jobs, args.tune_args.split(), args.keep_journals)
                rows.append(row)
                print(json.dumps(row), flush=True)
                write(rows, args.out)
    write(rows, args.out)
    print(json.dumps(summarise(rows), indent=2))


if __name__ == "__main__":
    main()
