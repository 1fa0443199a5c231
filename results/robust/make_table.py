"""The paper's controller and the design tuned with faults (studies/robust_faults.toml), each
evaluated nominal and under every scenario of the shipped fault set, on the study's pulses (issue
#13 section 2). Run after the study, from the repository root:

    seattune tune studies/robust_faults.toml --n-jobs 2
    seattune export studies/robust_faults.toml --trial best --out results/robust/best.toml
    seattune tune results/robust/quickstart_study_40_trials.toml --n-jobs 2 --results /tmp/quickstart40
    seattune export results/robust/quickstart_study_40_trials.toml --results /tmp/quickstart40 --trial best --out results/robust/quickstart_best.toml
    python results/robust/make_table.py

Writes results/robust/table.csv (one row per design and scenario), per_pulse.csv and
scores.png (total score per scenario, the three designs and the passive seat). The designs:
the paper's (the model defaults), the one tuned with faults (best.toml) and, to tell what the
stroke limit costs from what robust tuning does, the best feasible design of the nominal
quickstart study (same design variables and constraints, no faults; quickstart_best.toml)."""

from __future__ import annotations

import csv
import sys
import tomllib
from pathlib import Path

import numpy as np

from seattune.model.faults import load_fault_set
from seattune.optimize.study import load_study
from seattune.pulses.io import resolve_pulses
from seattune.simulation.batch import evaluate_pulses
from seattune.simulation.faulted import evaluate_scenarios

HERE = Path(__file__).parent
ROOT = HERE.parent.parent
study = load_study(ROOT / "studies" / "robust_faults.toml")
fault_set = load_fault_set(ROOT / "studies" / "faults" / "prototype.toml")
pulses = resolve_pulses(study.pulse_set)


def design(file: Path) -> dict:
    """The design variables' values of an exported parameter file ``file``."""
    if not file.is_file():
        sys.exit(f"{file}: missing; run the export commands in this file's docstring")
    best = tomllib.loads(file.read_text())
    return {k: float(best["parameters"][k]["value"]) for k in (v.name for v in study.variables)}


designs = {"paper": {}, "tuned": {**study.fixed, **design(HERE / "best.toml")},
           "nominal_tuned": design(HERE / "quickstart_best.toml")}
tuned_for = set(study.faults.names)

passive = evaluate_pulses("passive", None, pulses, protocol=study.protocol, n_jobs=2)
rows, per_pulse = [], []
for design, params in designs.items():
    by = evaluate_scenarios("semiactive", params, pulses, list(fault_set.scenarios), protocol=study.protocol,
                            controller=study.controller, n_jobs=2)
    nominal = None
    for name, evs in by.items():
        total = sum(ev.score["points"] for ev in evs)
        nominal = total if nominal is None else nominal
        stroke = [ev.criteria["xsp_max_cm"] for ev in evs]
        rows.append({"design": design, "scenario": name, "in_study": name in tuned_for,
                     "total_score": round(total, 2), "change_vs_nominal": round(total - nominal, 2),
                     "mean_NIC_m2_s2": round(float(np.mean([ev.criteria["NIC"] for ev in evs])), 2),
                     "largest_stroke_cm": round(max(stroke), 2), "pulses_past_12cm": sum(s > 12.0 for s in stroke),
                     "capped_pulses": sum(bool(ev.score["capped"]) for ev in evs),
                     "fault_seed": next(s.seed for s in fault_set.scenarios if s.name == name)})
        per_pulse += [{"design": design, "scenario": name, "pulse": ev.pulse, "score": round(ev.score["points"], 4),
                       "NIC_m2_s2": round(ev.criteria["NIC"], 3), "stroke_cm": round(ev.criteria["xsp_max_cm"], 3)}
                      for ev in evs]
        print(rows[-1])
passive_total = sum(ev.score["points"] for ev in passive)
print(f"passive: {passive_total:.2f}")


def write(path, rows):
    """Write ``rows`` (dicts with the same keys) as the CSV ``path``."""
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


write(HERE / "table.csv", rows)
write(HERE / "per_pulse.csv", per_pulse)

from matplotlib.figure import Figure  # noqa: E402

names = list(fault_set.names())
paper = {r["scenario"]: r["total_score"] for r in rows if r["design"] == "paper"}
tuned_s = {r["scenario"]: r["total_score"] for r in rows if r["design"] == "tuned"}
nominal_s = {r["scenario"]: r["total_score"] for r in rows if r["design"] == "nominal_tuned"}
fig = Figure(figsize=(14, 5.2), layout="constrained")
ax = fig.add_subplot()
x = np.arange(len(names))
ax.bar(x - 0.27, [paper[n] for n in names], 0.27, label="paper's controller (Tables 2-4)", color="#888888")
ax.bar(x, [nominal_s[n] for n in names], 0.27, label="tuned nominal (quickstart, 40 trials)", color="#ff7f0e")
ax.bar(x + 0.27, [tuned_s[n] for n in names], 0.27, label="tuned with faults, worst case (studies/robust_faults.toml)",
       color="#1f77b4")
ax.axhline(passive_total, color="k", ls="--", lw=1, label=f"passive seat ({passive_total:.2f})")
ax.set_xticks(x, [n + (" *" if n in tuned_for else "") for n in names], rotation=60, ha="right")
lo = min(min(paper.values()), min(tuned_s.values()), min(nominal_s.values()), passive_total)
ax.set_ylim(lo - 2, 3 * len(pulses) + 0.5)
ax.set_ylabel(f"total Euro NCAP score over {len(pulses)} pulses (kaya2024)")
ax.set_title("Semiactive seat under the shipped fault scenarios (* = in the robust study)")
ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=8)
fig.savefig(HERE / "scores.png", dpi=120)
