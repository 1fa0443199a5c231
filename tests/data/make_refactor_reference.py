"""Write tests/data/refactor_reference.json: what the command line produces on small studies, kept
so that the architecture refactor (issue #21) can prove it changed no number.

Every value is recorded as Python's ``repr`` of the float (which round-trips exactly), and
``tests/test_refactor_identity.py`` compares with ``==``: bit-identical, not close. The cases run
through the command line, which the refactor keeps, so the same function produces the reference
before and the comparison after:

- ``tune`` with TPE on SN16 and TR24 (two variables, 6 trials, the paper's design first);
- ``tune`` with NSGA-II on two objectives (capping percentage and seatback packaging, as the Pareto studies; population 4, 8 trials);
- ``tune --gradient`` (the exact-model trust region, 1 iteration) into the TPE study;
- ``export --trial best`` (the parameter file without its provenance, which names a time);
- ``evaluate --compare`` on SN16 (every criterion of both seats, as written to the CSV);
- ``pareto`` on the committed fronts (results/pareto/*_front.csv): its summary and CSVs.

Run from the repository root: ``python3 tests/data/make_refactor_reference.py`` (about 2 min).
Regenerate only when the physics is meant to change, and say so in the commit.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
OUT = Path(__file__).with_name("refactor_reference.json")

_STUDY = """
[study]
name = "{name}"
seat = "semiactive"
seed = 5
start_from_paper = true

[method]
name = "{method}"
{options}

[budget]
n_trials = {n}

[pulses]
set = "SN16,TR24"
weighting = "uniform"

{objectives}

[constraints]
max_seatpan_stroke_cm = 12.0
max_seatback_rotation_deg = 32.0
no_capping = true

[[parameters]]
name = "control.Kv"
lower = 100.0
upper = 1000.0
log = true

[[parameters]]
name = "control.K_MR"
lower = 0.0005
upper = 0.05
log = true
"""

_SCORE = '[[objectives]]\nkind = "score_margin"\nmargin = "hpl"\nmargin_weight = 0.1\n'
_FRONT = ('[[objectives]]\nkind = "capping_percent"\ncriteria = { NIC = 1.0, Nkm = 1.0, Fsh_pos = 0.5, Fsh_neg = 0.5 }\n'
          '\n[[objectives]]\nkind = "packaging"\nquantity = "seatback_top"\n')

#: user attributes that name a time, a host or a process, or (``bases``: the parameter bases'
#: keys, optimize/_provenance.py) hash the git commit: they differ from run to run or commit to commit
_VOLATILE = ("time", "duration", "host", "pid", "worker", "started", "finished", "elapsed", "bases")


def _cli(*args: str) -> str:
    proc = subprocess.run([sys.executable, "-m", "seattune.cli", "--quiet", *args], cwd=ROOT,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"seattune {' '.join(args)} failed:\n{proc.stdout}\n{proc.stderr}")
    return proc.stdout


def _exact(value):
    """Floats as their repr (exact round trip); containers recursively; the rest as they are."""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, dict):
        return {str(k): _exact(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))
                if not any(word in str(k).lower() for word in _VOLATILE)}
    if isinstance(value, (list, tuple)):
        return [_exact(v) for v in value]
    return value


def _trials(name: str, results: Path) -> list[dict]:
    import optuna

    from seattune.optimize._runner import open_storage

    optuna.logging.set_verbosity(optuna.logging.ERROR)
    st = optuna.load_study(study_name=name, storage=open_storage(str(results / name / "journal.log")))
    return [{"number": t.number, "state": t.state.name, "params": _exact(t.params),
             "values": _exact(t.values), "user_attrs": _exact(t.user_attrs)} for t in st.trials]


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def reference() -> dict:
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        res = tmp / "results"
        tpe = tmp / "ident-tpe.toml"
        tpe.write_text(_STUDY.format(name="ident-tpe", method="tpe", options="n_startup_trials = 3", n=6,
                                     objectives=_SCORE))
        _cli("tune", str(tpe), "--results", str(res))
        out["tpe"] = _trials("ident-tpe", res)
        _cli("tune", str(tpe), "--results", str(res), "--gradient", "--iterations", "1")
        out["tpe+trust_region"] = _trials("ident-tpe", res)
        best = tmp / "best.toml"
        _cli("export", str(tpe), "--trial", "best", "--out", str(best), "--results", str(res))
        exported = tomllib.loads(best.read_text())
        exported.pop("provenance", None)
        out["export_best"] = _exact(exported)

        front = tmp / "ident-front.toml"
        front.write_text(_STUDY.format(name="ident-front", method="nsga2", options="population_size = 4", n=8,
                                       objectives=_FRONT))
        _cli("tune", str(front), "--results", str(res))
        out["nsga2"] = _trials("ident-front", res)

        compare = tmp / "compare.csv"
        _cli("evaluate", "--seat", "semiactive", "--pulses", "SN16", "--compare", "--out", str(compare))
        out["evaluate_compare_csv"] = compare.read_text()

        pdir = tmp / "pareto"
        fronts = sorted(str(p) for p in (ROOT / "results" / "pareto").glob("*_front.csv"))
        _cli("pareto", *fronts, "--out", str(pdir))
        out["pareto"] = {p.name: (p.read_text() if p.suffix in (".csv", ".json") else None)
                         for p in sorted(pdir.iterdir()) if p.suffix in (".csv", ".json")}
    return out


if __name__ == "__main__":
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=ROOT).stdout.strip()
    OUT.write_text(json.dumps({"generated_from_commit": commit, "cases": reference()}, indent=1) + "\n")
    print(f"wrote {OUT}")
