"""Tuning studies: study-file validation, running, resume after SIGKILL, failed trials,
export round trip, Pareto filter and hypervolume."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import optuna
import pytest
from click.testing import CliRunner

from seattune.cli import cli
from seattune.errors import InputError
from seattune.optimize.pareto import hypervolume_2d, non_dominated
from seattune.optimize.study import load_study
from conftest import small_study_text

def _study(tmp_path, name="small", method="random", n=3, extra=""):
    f = tmp_path / f"{name}.toml"
    f.write_text(small_study_text(name, n, method=method) + extra)
    return f


# ------------------------------------------------------------------ validation
@pytest.mark.parametrize("edit, fragment", [
    (lambda s: s.replace('seat = "semiactive"', 'seat = "sporty"'), "study.seat"),
    (lambda s: s.replace('name = "random"', 'name = "annealing"'), "method.name"),
    (lambda s: s.replace("n_trials = 3", "n_trials = 0"), "budget.n_trials"),
    (lambda s: s.replace('kind = "score"', 'kind = "beauty"'), "objectives[0].kind"),
    (lambda s: s.replace('name = "control.Kv"', 'name = "control.Kvv"'), "control.Kvv"),
    (lambda s: s.replace("upper = 400.0", "upper = 1e9"), "admissible range"),
    (lambda s: s.replace("lower = 100.0", 'lower = "low"'), "parameters[0].lower"),
    (lambda s: s + '\n[fixed]\n"seat.kelvin.k" = 1.0\n', "fixed.seat.kelvin.k"),  # passive-only
    (lambda s: s + '\n[fixed]\n"control.Kp" = -1.0\n', "fixed.control.Kp"),
    (lambda s: s + '\n[typo]\nx = 1\n', "unknown keys"),
    (lambda s: s.replace("[budget]\nn_trials = 3", "[budget]"), "n_trials or timeout_s"),
])
def test_bad_study_files_name_the_key(tmp_path, edit, fragment):
    f = tmp_path / "bad.toml"
    f.write_text(edit(small_study_text("bad", 3)))
    with pytest.raises(InputError) as err:
        load_study(f)
    assert fragment in str(err.value) and "bad.toml" in str(err.value)


def test_shipped_studies_are_valid():
    root = Path(__file__).resolve().parents[1] / "studies"
    files = [p for p in root.glob("*.toml") if p.name != "calibration.toml"]
    assert {p.stem for p in files} >= {"quickstart"}
    for f in files:
        load_study(f)


# ------------------------------------------------------------------ running, resume
def test_tune_runs_paper_first_and_resumes_without_repeating(tmp_path):
    f = _study(tmp_path)
    r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path)])
    assert r.exit_code == 0, r.output
    storage = str(tmp_path / "small" / "journal.log")
    st = optuna.load_study(study_name="small", storage=_journal(storage))
    assert len(st.trials) == 3 and st.trials[0].params == {"control.Kv": 250.0}  # the paper's Kv
    assert st.trials[0].user_attrs["origin"] == "paper"
    r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path), "--n-trials", "5"])
    assert r.exit_code == 0, r.output
    st = optuna.load_study(study_name="small", storage=_journal(storage))
    kv = [t.params["control.Kv"] for t in st.trials]
    assert len(kv) == 5 and len(set(kv)) == 5  # resumed with new proposals, nothing repeated
    # each trial records its per-pulse points compactly, and its constraints by name and as
    # Optuna's list (what optuna-dashboard shows)
    t = st.trials[1]
    assert t.user_attrs["pulses"]["name"] == ["SN16"] and len(t.user_attrs["pulses"]["points"]) == 1
    assert list(t.user_attrs["constraints"]) == ["seatpan_stroke_cm", "seatback_rotation_deg", "capped_pulses"]
    assert t.system_attrs["constraints"] == list(t.user_attrs["constraints"].values())


def _journal(path):
    from seattune.optimize._runner import open_storage

    return open_storage(path)


def test_resume_after_sigkill_loses_and_repeats_nothing(tmp_path):
    f = _study(tmp_path, name="killed", n=200)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "seattune.cli", "tune", str(f), "--results", str(tmp_path)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, start_new_session=True)
    storage = tmp_path / "killed" / "journal.log"
    deadline = time.time() + 240
    while time.time() < deadline:
        time.sleep(1)
        if storage.exists():
            st = optuna.load_study(study_name="killed", storage=_journal(str(storage)))
            if sum(t.state.name == "COMPLETE" for t in st.trials) >= 3:
                break
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    st = optuna.load_study(study_name="killed", storage=_journal(str(storage)))
    before = {t.number: (t.state.name, dict(t.params)) for t in st.trials}
    completed_before = {n for n, (s, _) in before.items() if s == "COMPLETE"}
    assert len(completed_before) >= 3
    total = len(before) + 2
    r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path), "--n-trials", str(total)])
    assert r.exit_code == 0, r.output
    st = optuna.load_study(study_name="killed", storage=_journal(str(storage)))
    after = {t.number: t for t in st.trials}
    assert all(after[n].state.name == "COMPLETE" and dict(after[n].params) == before[n][1] for n in completed_before)
    assert not [t for t in st.trials if t.state.name == "RUNNING"]
    stale = [n for n, (s, _) in before.items() if s == "RUNNING"]
    assert all(after[n].state.name == "FAIL" for n in stale)
    kv = [t.params["control.Kv"] for t in st.trials if t.state.name == "COMPLETE"]
    assert len(kv) == len(set(kv)) and len(st.trials) == total


def test_a_failed_simulation_fails_the_trial_not_the_study(tmp_path):
    extra = textwrap.dedent("""
        [[parameters]]
        name = "seat.stop.k"
        choices = [1.0e9]
        kind = "choice"
        """)
    f = _study(tmp_path, name="failing", n=2, extra=extra + '\n[fixed]\n"seat.breakaway.k" = 1.0e9\n')
    text = f.read_text().replace("[study]", "[study]\nstart_from_paper = false")
    f.write_text(text)
    from seattune.optimize import problem as problem_mod
    from seattune.simulation import batch

    real = batch.evaluate_pulses

    def exploding(seat, params, pulses, **kw):
        evs = real(seat, params, pulses, **kw)
        return [batch.PulseEvaluation(ev.pulse, ev.number, ev.delta_v_kmh, ev.limits,
                                      error="non-finite state at t = 0.0420 s") for ev in evs]

    problem_mod.evaluate_pulses = exploding
    try:
        r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path)])
    finally:
        problem_mod.evaluate_pulses = real
    assert r.exit_code == 0, r.output
    st = optuna.load_study(study_name="failing", storage=_journal(str(tmp_path / "failing" / "journal.log")))
    assert [t.state.name for t in st.trials] == ["FAIL", "FAIL"]
    assert "non-finite" in st.trials[0].user_attrs["error"]
    r = CliRunner().invoke(cli, ["status", "failing", "--results", str(tmp_path)])
    assert r.exit_code == 0 and "non-finite" in r.output


# ------------------------------------------------------------------ export
def test_export_round_trip_reproduces_the_recorded_objective(tmp_path):
    f = _study(tmp_path, name="exp", n=2)
    text = f.read_text().replace("[[objectives]]", "[constraints]\nno_capping = false\nmax_seatpan_stroke_cm = 100.0\n"
                                 "max_seatback_rotation_deg = 90.0\n\n[[objectives]]")
    f.write_text(text)
    assert CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path)]).exit_code == 0
    out = tmp_path / "best.toml"
    r = CliRunner().invoke(cli, ["export", str(f), "--trial", "best", "--out", str(out), "--results", str(tmp_path)])
    assert r.exit_code == 0, r.output
    import tomllib

    doc = tomllib.loads(out.read_text())
    assert doc["provenance"]["study"] == "exp" and len(doc["provenance"]["study_file_sha256"]) == 64
    assert doc["provenance"]["git_commit"] and doc["provenance"]["package_version"]
    recorded = doc["objectives"]["weighted_score_points"]
    from seattune.model.parameters import read_parameter_values
    from seattune.optimize.problem import TuningProblem

    values = read_parameter_values(out)
    again = TuningProblem(load_study(f)).evaluate(values).values[0]
    assert again == recorded  # exactly: every parameter written at full precision
    csv_out = tmp_path / "eval.csv"
    r = CliRunner().invoke(cli, ["evaluate", "--seat", "semiactive", "--pulses", "SN16", "--params", str(out),
                                 "--out", str(csv_out)])
    assert r.exit_code == 0, r.output
    assert float(csv_out.read_text().splitlines()[1].split(",")[-2]) == pytest.approx(recorded, rel=1e-5)


# ------------------------------------------------------------------ Pareto
def test_non_dominated_and_hypervolume_of_a_known_front():
    pts = np.array([[1.0, 4.0], [2.0, 2.0], [4.0, 1.0], [3.0, 3.0], [2.0, 2.0], [5.0, 5.0]])
    mask = non_dominated(pts)
    assert sorted(map(tuple, pts[mask])) == [(1.0, 4.0), (2.0, 2.0), (4.0, 1.0)]
    # staircase against (5, 5): 4*1 + 3*2 + 1*1 = 11
    assert hypervolume_2d(pts, (5.0, 5.0)) == pytest.approx(11.0)
    assert hypervolume_2d(np.array([[6.0, 6.0]]), (5.0, 5.0)) == 0.0
    # a single point: a rectangle
    assert hypervolume_2d(np.array([[1.0, 2.0]]), (3.0, 5.0)) == pytest.approx(6.0)


# ------------------------------------------------------------------ gradients
@pytest.mark.xdist_group("smooth")  # with the other tests of the smooth model (tests/test_gradient.py)
def test_ad_gradient_of_the_smooth_objective_matches_central_differences(tmp_path):
    from seattune.optimize.problem import TuningProblem
    from seattune.optimize.smooth_objective import build_smooth_objective

    extra = '\n[[parameters]]\nname = "control.K_MR"\nlower = 0.001\nupper = 0.02\nlog = true\n'
    f = _study(tmp_path, name="grad", extra=extra)
    f.write_text(f.read_text().replace('kind = "score"', 'kind = "capping_percent"'))
    problem = TuningProblem(load_study(f))
    x0 = np.log10([250.0, 0.005])
    # at the start of the continuation schedule the objective is smooth enough for central
    # differences to be accurate (at eps << 1 the bang-bang controller makes it rough: FD noise)
    obj = build_smooth_objective(problem, x0, 3.0, jit=False)
    J, dJ, g, dg = obj(x0)
    assert np.all(np.isfinite(dJ)) and np.all(np.isfinite(dg)) and dg.shape == (2, 2)  # stroke and capping (SN16 is not a high-severity pulse)
    h = 1e-4  # (1e-3 in log10 units gave a truncation error of 0.2 % in K_MR on the articulated-spine plant)
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        plus, minus = obj(x0 + e), obj(x0 - e)
        fd = (plus[0] - minus[0]) / (2 * h)
        assert dJ[j] == pytest.approx(fd, rel=2e-3), (j, dJ[j], fd)
        fd_g = (plus[2] - minus[2]) / (2 * h)
        np.testing.assert_allclose(dg[:, j], fd_g, rtol=5e-3, atol=1e-6 * max(1.0, np.max(np.abs(fd_g))))
    # tightening the smoothing brings the smooth objective towards the exact one
    exact = problem.evaluate({"control.Kv": 250.0, "control.K_MR": 0.005}).values[0]
    tighter_obj = build_smooth_objective(problem, x0, 0.3, jit=False)
    tighter = tighter_obj.value(x0)
    assert abs(tighter - exact) < abs(J - exact)
    # the smooth constraints differ from the exact ones (the smoothed model and the log-sum-exp
    # maxima), by less at smaller eps: the offset SLSQP's constraints subtract at a level's start
    from seattune.optimize.gradient import constraint_offset

    bias = constraint_offset(problem, x0, g)[0]
    bias_tight = constraint_offset(problem, x0, tighter_obj(x0)[2])[0]
    assert abs(bias_tight) < abs(bias), (bias_tight, bias)


@pytest.mark.slow
@pytest.mark.xdist_group("smooth")  # with the other tests of the smooth model (tests/test_gradient.py)
def test_gradient_result_is_reevaluated_exactly_into_the_same_study(tmp_path):
    f = _study(tmp_path, name="hyb", n=2)
    f.write_text(f.read_text().replace('kind = "score"', 'kind = "capping_percent"'))
    assert CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path)]).exit_code == 0
    r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path), "--hybrid", "--gradient-from", "smooth", "--smoothing", "1.0",
                                 "--iterations", "2", "--no-jit"])
    assert r.exit_code == 0, r.output
    st = optuna.load_study(study_name="hyb", storage=_journal(str(tmp_path / "hyb" / "journal.log")))
    last = st.trials[-1]
    iterates = [t for t in st.trials[2:-1] if t.user_attrs["origin"] == "gradient-iterate"]
    assert 1 <= len(iterates) == len(st.trials) - 3 and last.user_attrs["origin"] == "gradient"
    assert last.params in [t.params for t in iterates]  # the level's result is one of its checked iterates
    from seattune.optimize.problem import TuningProblem

    again = TuningProblem(load_study(f)).evaluate(dict(last.params)).values[0]
    assert again == last.values[0]  # the stored value is the exact model's


PARETO_STUDY = """
[study]
name = "{name}"
seat = "{seat}"
seed = 5
start_from_paper = false

[method]
name = "random"

[budget]
n_trials = 3

[pulses]
set = "SN16"

[constraints]
no_capping = false
max_seatpan_stroke_cm = 100.0
max_seatback_rotation_deg = 90.0

[[objectives]]
kind = "capping_percent"
criteria = {{ NIC = 1.0, Nkm = 1.0 }}

[[objectives]]
kind = "packaging"
quantity = "seatback_top"

[[parameters]]
name = "{var}"
lower = {lo}
upper = {hi}
log = true
"""


def test_pareto_command_overlays_fronts_with_hypervolumes(tmp_path):
    files = []
    for name, seat, var, lo, hi in (("pp", "passive", "seat.kelvin.c", 500.0, 8000.0),
                                    ("ps", "semiactive", "control.Kv", 100.0, 400.0)):
        f = tmp_path / f"{name}.toml"
        f.write_text(PARETO_STUDY.format(name=name, seat=seat, var=var, lo=lo, hi=hi))
        assert CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path)]).exit_code == 0
        files.append(str(f))
    out = tmp_path / "pareto"
    r = CliRunner().invoke(cli, ["pareto", *files, "--out", str(out), "--results", str(tmp_path)])
    assert r.exit_code == 0, r.output
    import json

    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["studies"]) == {"pp", "ps"}
    assert summary["reference_point"] == [100.0, 50.0]  # fixed, not from the data
    assert all(s["hypervolume"] > 0 and s["front_size"] >= 1 for s in summary["studies"].values())
    assert set(summary["paper_designs"]) == {"paper passive seat", "paper semiactive seat"}
    assert summary["comparison"]["baseline"] == "pp" and summary["comparison"]["candidate"] == "ps"
    for name in ("fronts.png", "front_comparison.png", "hypervolume_history.png", "pp_front.csv",
                 "front_comparison.csv", "hypervolume_history.csv"):
        assert (out / name).stat().st_size > 0, name
    assert "front against front" in r.output and "convergence unknown" in r.output  # 3 trials: 1 generation
    history = (out / "hypervolume_history.csv").read_text().splitlines()
    assert history[0] == "study,generation,trials,feasible,front_size,hypervolume" and len(history) == 3
    r = CliRunner().invoke(cli, ["pareto", *files, "--out", str(out), "--results", str(tmp_path),
                                 "--reference", "1e4,1e4", "--no-paper-designs"])
    assert r.exit_code == 0, r.output
    again = json.loads((out / "summary.json").read_text())
    assert again["reference_point"] == [1e4, 1e4] and not again["paper_designs"]
    assert all(again["studies"][n]["hypervolume"] > summary["studies"][n]["hypervolume"] for n in ("pp", "ps"))


def test_pareto_max_trials_reads_the_first_trials_of_each_study(tmp_path):
    """compare_fronts(max_trials=N) is the analysis of each study's trials numbered below N: its
    hypervolume is that of those trials' feasible values, computed here from the storage, and a
    front file (which keeps only its front) refuses a budget."""
    from seattune.optimize import compare_fronts
    from seattune.optimize._store import open_study
    from seattune.optimize.pareto import REFERENCE_POINTS

    study = tmp_path / "pp.toml"
    study.write_text(PARETO_STUDY.format(name="pp", seat="passive", var="seat.kelvin.c", lo=500.0, hi=8000.0)
                     .replace("n_trials = 3", "n_trials = 6"))
    assert CliRunner().invoke(cli, ["tune", str(study), "--results", str(tmp_path)]).exit_code == 0
    trials = [t for t in open_study(str(study), storage=None, results_dir=tmp_path)[0].trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(trials) == 6
    ref = [REFERENCE_POINTS["weighted_capping_percent"][0], REFERENCE_POINTS["packaging_seatback_top_cm"][0]]
    for n in (2, 4, 6):
        first = np.array([t.values for t in trials if t.number < n and t.user_attrs["feasible"]])
        fc = compare_fronts([str(study)], results_dir=tmp_path, paper_designs=False, max_trials=n)
        assert fc.studies["pp"].trials == n
        assert fc.studies["pp"].hypervolume == pytest.approx(hypervolume_2d(first[non_dominated(first)], ref), rel=1e-12)
    fc.write(tmp_path / "out")
    with pytest.raises(InputError, match="front file"):
        compare_fronts([str(tmp_path / "out" / "pp_front.csv")], paper_designs=False, max_trials=3)


def test_pareto_figure_names_objectives_with_units_and_direction():
    from types import SimpleNamespace

    from seattune.optimize.front_plots import plot_fronts

    fronts = {"pp": (SimpleNamespace(seat="passive"), [(None, (40.0, 9.0)), (None, (30.0, 12.0))]),
              "ps": (SimpleNamespace(seat="semiactive"), [(None, (35.0, 6.0))])}
    fig = plot_fronts(fronts, {"paper passive seat": (45.0, 10.0)},
                      ["weighted_capping_percent", "packaging_seatback_top_cm"], ["minimize", "minimize"])
    (ax,) = fig.axes
    assert "(% of capping limit)" in ax.get_xlabel() and "lower is better" in ax.get_xlabel()
    assert "seatback top-edge displacement (cm)" in ax.get_ylabel() and "minimized" in ax.get_ylabel()
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [ln.get_label() for ln in ax.get_lines()]
    assert len(ax.get_lines()) == 3 and "pp" in ax.get_title() and "ps" in ax.get_title()
    score = plot_fronts(fronts, {}, ["weighted_score_points", "packaging_seatpan_cm"], ["maximize", "minimize"])
    assert "higher is better" in score.axes[0].get_xlabel() and "(points" in score.axes[0].get_xlabel()


def test_symbolic_cfc_filter_is_the_criteria_filter():
    from seattune.criteria.filters import cfc_filter, cfc_filter_function as filter_function

    rng = np.random.default_rng(1)
    for n in (3, 150, 1201):  # shorter than the CFC 60 pad (167 samples: held reflection) and longer
        x = rng.normal(size=n)
        for cfc in (60, 600):
            y = np.asarray(filter_function(x.size, 1e-4, cfc)(x[None, :])).ravel()
            assert np.max(np.abs(y - cfc_filter(x, 1e-4, cfc))) < 1e-12 * np.max(np.abs(x))


def test_study_controller_selects_the_model_and_its_parameters(tmp_path):
    from seattune.optimize.problem import TuningProblem
    from seattune.simulation.batch import evaluate_pulses

    text = small_study_text("sky", 1).replace('seat = "semiactive"', 'seat = "semiactive"\ncontroller = "skyhook"')
    text = text.replace('name = "control.Kv"\nlower = 100.0\nupper = 400.0',
                        'name = "control.c_sky"\nlower = 500.0\nupper = 8000.0')
    f = tmp_path / "sky.toml"
    f.write_text(text)
    study = load_study(f)
    assert study.controller == "skyhook" and load_study(_study(tmp_path)).controller == "paper"
    value = TuningProblem(study).evaluate({"control.c_sky": 4000.0}).values[0]
    from seattune.pulses.library import get_pulse

    ev = evaluate_pulses("semiactive", {"control.c_sky": 4000.0}, [get_pulse("SN16")], controller="skyhook")[0]
    assert value == pytest.approx(ev.score["points"])  # the score objective (maximised) of the one pulse
    # a paper-controller parameter is not a parameter of the skyhook model; bad controllers are named
    f.write_text(text.replace('name = "control.c_sky"\nlower = 500.0\nupper = 8000.0',
                              'name = "control.Kv"\nlower = 100.0\nupper = 400.0'))
    with pytest.raises(InputError, match="control.Kv"):
        load_study(f)
    f.write_text(text.replace('controller = "skyhook"', 'controller = "pid"'))
    with pytest.raises(InputError, match=r"study.controller.*'pid': expected one of"):
        load_study(f)
    f.write_text(text.replace('seat = "semiactive"', 'seat = "passive"'))
    with pytest.raises(InputError, match="passive seat has no controller"):
        load_study(f)
