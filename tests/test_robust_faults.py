"""Robust tuning over fault scenarios (``[faults]`` in study files, optimize/study.py and
optimize/problem.py): the aggregated objectives and constraints of a tiny study (2 pulses,
2 scenarios) against the same quantities computed by hand from separate per-scenario
evaluations, the nominal-only study against the study without faults, and the file errors."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from seattune.cli import cli
from seattune.errors import InputError
from seattune.model.faults import load_fault_set
from seattune.optimize.problem import TuningProblem
from seattune.optimize.study import load_study
from seattune.pulses.io import resolve_pulses
from seattune.simulation.faulted import evaluate_scenarios

FAULTS = """seed = 3
[[scenario]]
name = "nominal"
[[scenario]]
name = "lost"
effects = [{kind = "power_loss", time_ms = 0}]
[[scenario]]
name = "late"
effects = [{kind = "delay", signal = "all", ms = 5}]
"""

STUDY = """[study]
seat = "semiactive"
[budget]
n_trials = 2
[pulses]
set = "SN16,TR24"
[[objectives]]
kind = "score"
[[objectives]]
kind = "capping_percent"
[[objectives]]
kind = "packaging"
quantity = "seatpan"
[constraints]
max_seatpan_stroke_cm = 12.0
[[parameters]]
name = "control.Kv"
lower = 50.0
upper = 5000.0
"""


def _files(tmp_path, faults: str | None, fault_text=FAULTS):
    (tmp_path / "sets").mkdir(exist_ok=True)
    (tmp_path / "sets" / "f.toml").write_text(fault_text)
    (tmp_path / "studies").mkdir(exist_ok=True)
    f = tmp_path / "studies" / "s.toml"
    f.write_text(STUDY + (f"[faults]\n{faults}\n" if faults is not None else ""))
    return f


DESIGN = {"control.Kv": 300.0}


@pytest.fixture(scope="module")
def by_hand(tmp_path_factory):
    """Each scenario evaluated alone, its objectives computed by hand from the pulse records."""
    tmp = tmp_path_factory.mktemp("hand")
    (tmp / "f.toml").write_text(FAULTS)
    scenarios = load_fault_set(tmp / "f.toml").select(["nominal", "lost"])
    by = evaluate_scenarios("semiactive", DESIGN, resolve_pulses("SN16,TR24"), scenarios)
    out = {}
    for name, evs in by.items():
        pts = [ev.score["points"] for ev in evs]
        cap = [np.mean([min(v, 1e3) for v in ev.percent_of_capping.values()]) for ev in evs]
        stroke = [ev.criteria["xsp_max_cm"] for ev in evs]
        out[name] = {"score": (pts[0] + pts[1]) / 2, "capping": (cap[0] + cap[1]) / 2, "stroke": max(stroke),
                     "c_stroke": max(stroke) - 12.0, "c_rot": ev_rot(evs) - 32.0,
                     "c_cap": sum(ev.score["capped"] for ev in evs) - 0.5}
    return out


def ev_rot(evs):
    return max(ev.criteria["seatback_rot_max_deg"] for ev in evs if ev.limits == "high")


@pytest.mark.parametrize("aggregate", ["worst", "mean"])
def test_aggregates_are_the_per_scenario_values_by_hand(tmp_path, by_hand, aggregate):
    study = load_study(_files(tmp_path, f'file = "../sets/f.toml"\nscenarios = ["nominal", "lost"]\n'
                                        f'aggregate = "{aggregate}"'))
    ev = TuningProblem(study).evaluate(DESIGN)
    n, lost = by_hand["nominal"], by_hand["lost"]
    # the faults matter on these pulses (else worst and mean could not differ and the test could not fail)
    assert lost["score"] < n["score"] - 0.05 and lost["stroke"] > n["stroke"] + 0.5
    if aggregate == "worst":  # score maximised: the smaller; capping, packaging minimised: the larger
        want = (min(n["score"], lost["score"]), max(n["capping"], lost["capping"]), max(n["stroke"], lost["stroke"]))
        cons = [max(n[k], lost[k]) for k in ("c_stroke", "c_rot", "c_cap")]
    else:
        want = tuple((n[k] + lost[k]) / 2 for k in ("score", "capping", "stroke"))
        cons = [(n[k] + lost[k]) / 2 for k in ("c_stroke", "c_rot", "c_cap")]
    assert ev.values == pytest.approx(want, rel=1e-12)
    assert ev.constraints == pytest.approx(cons, rel=1e-12)
    assert list(ev.scenarios) == ["nominal", "lost"]
    assert ev.scenarios["lost"].values[0] == pytest.approx(lost["score"], rel=1e-12)
    assert [p.pulse for p in ev.pulses] == ["SN16~nominal", "TR24~nominal", "SN16~lost", "TR24~lost"]
    attrs = TuningProblem(study).trial_attrs(ev)
    assert attrs["scenario_scores"] == pytest.approx({"nominal": n["score"], "lost": lost["score"]}, rel=1e-12)
    assert attrs["weighted_score"] == pytest.approx(want[0], rel=1e-12)  # score: the aggregated objective


def test_nominal_only_is_the_study_without_faults(tmp_path):
    plain = TuningProblem(load_study(_files(tmp_path, None))).evaluate(DESIGN)
    faulted = TuningProblem(load_study(_files(tmp_path, 'file = "../sets/f.toml"\nscenarios = ["nominal"]'))) \
        .evaluate(DESIGN)
    # 1e-6, not 1e-9: at 10 kHz the fault chain's round-off flips single controller decisions
    # (docs/model.md, "Round-off and the controller's switching"; measured 7.5e-8 here)
    assert faulted.values == pytest.approx(plain.values, rel=1e-6)
    assert faulted.constraints == pytest.approx(plain.constraints, rel=1e-6, abs=1e-6)


def test_default_is_every_scenario_and_worst(tmp_path):
    study = load_study(_files(tmp_path, 'file = "../sets/f.toml"'))
    assert study.faults.names == ("nominal", "lost", "late") and study.faults.aggregate == "worst"
    assert study.faults.file == str((tmp_path / "sets" / "f.toml").resolve())  # relative to the study file


def test_a_changed_fault_set_is_a_changed_problem_and_the_storage_keeps_it(tmp_path):
    f = _files(tmp_path, 'file = "../sets/f.toml"')
    before = load_study(f)
    stored = before.stored
    (tmp_path / "sets" / "f.toml").write_text(FAULTS.replace("ms = 5", "ms = 2"))
    after = load_study(f)
    assert before.problem_changes(after) == ["faults"] and before.file_sha256 != after.file_sha256
    # the stored definition is the one the study ran with, whatever the fault file holds now
    again = load_study(f, text=stored)
    assert again.problem_changes(before) == [] and again.file_sha256 == before.file_sha256
    (tmp_path / "sets" / "f.toml").unlink()
    assert load_study(f, text=stored).faults == before.faults
    # another aggregate is another problem; the same scenarios from a moved file are not
    (tmp_path / "sets" / "g.toml").write_text(FAULTS)
    moved = f.read_text().replace("../sets/f.toml", "../sets/g.toml")
    assert load_study(f, text=moved).problem_changes(before) == []
    assert load_study(f, text=moved + 'aggregate = "mean"\n').problem_changes(before) == ["faults"]


@pytest.mark.parametrize("faults, fragment", [
    ('file = "../sets/none.toml"', "faults.file: '../sets/none.toml': no such file"),
    ('scenarios = ["nominal"]', "faults.file: missing"),
    ('file = "../sets/f.toml"\nscenarios = ["nominal", "gone"]', "faults.scenarios: 'gone': expected one of"),
    ('file = "../sets/f.toml"\nscenarios = []', "faults.scenarios: []: expected a non-empty list"),
    ('file = "../sets/f.toml"\nscenarios = ["lost", "lost"]', "listed twice"),
    ('file = "../sets/f.toml"\naggregate = "median"', "faults.aggregate: 'median': expected one of worst, mean"),
    ('file = "../sets/f.toml"\nweights = 1', "faults: unknown keys ['weights']"),
    ('file = 3', "faults.file: 3: expected str"),
])
def test_bad_faults_tables_name_the_key(tmp_path, faults, fragment):
    with pytest.raises(InputError) as exc:
        load_study(_files(tmp_path, faults))
    msg = str(exc.value)
    assert fragment in msg and "s.toml" in msg and "\n" not in msg


def test_faults_need_the_semiactive_seat_and_m50_and_bad_fault_files_name_theirs(tmp_path):
    f = _files(tmp_path, 'file = "../sets/f.toml"')
    with pytest.raises(InputError, match="expected seat = 'semiactive'"):
        load_study(f, text=f.read_text().replace('seat = "semiactive"', 'seat = "passive"'))
    with pytest.raises(InputError, match="m50 occupant only"):
        load_study(f, text=f.read_text().replace('seat = "semiactive"', 'seat = "semiactive"\noccupant = "f05"'))
    _files(tmp_path, 'file = "../sets/f.toml"', fault_text=FAULTS.replace("ms = 5", "ms = 5.55"))
    with pytest.raises(InputError, match=r"f\.toml: scenario"):
        load_study(f)
    r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path)])
    assert r.exit_code == 2 and "f.toml: scenario" in r.output


def test_shipped_robust_study_is_valid():
    study = load_study("studies/robust_faults.toml")
    assert study.faults is not None and "nominal" in study.faults.names and study.faults.aggregate == "worst"


def test_gradient_and_dask_refuse_a_study_with_faults(tmp_path):
    f = _files(tmp_path, 'file = "../sets/f.toml"')
    for args in (["--gradient", "--gradient-from", "smooth"], ["--backend", "dask", "--scheduler", "tcp://127.0.0.1:1"]):
        r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path), *args])
        assert r.exit_code == 2 and "[faults]" in r.output, r.output
