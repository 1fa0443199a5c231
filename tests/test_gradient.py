"""The gradient path as the user sees it: the smooth gradient points where the EXACT objective
goes, and a continuation level is kept only if the exact objective improves there."""

from __future__ import annotations

import numpy as np
import optuna
import pytest
from click.testing import CliRunner

from conftest import small_study_text
from seattune.cli import cli
from seattune.optimize.gradient import better, violation
from seattune.optimize.study import load_study

# under pytest-xdist on one worker with the other tests of the smooth model (group "smooth"):
# its compiled steps and CFC filter functions are built once in that process (lru caches)
pytestmark = pytest.mark.xdist_group("smooth")

CONSTRAINTS = "\n[constraints]\nmax_seatpan_stroke_cm = 12.0\nmax_seatback_rotation_deg = 32.0\nno_capping = true\n"


def _study(tmp_path, name):
    text = small_study_text(name, 2, parameters=("control.Kv", "control.K_MR"))
    text = text.replace('kind = "score"', 'kind = "score_margin"') + CONSTRAINTS
    f = tmp_path / f"{name}.toml"
    f.write_text(text)
    return f


def test_better_is_feasibility_first():
    assert better((0.0, -3.0), (0.0, -2.9))          # both feasible: the objective decides
    assert not better((0.0, -2.9), (0.0, -3.0))
    assert better((0.1, 5.0), (0.2, -10.0))           # less violation wins whatever the objective
    assert not better((0.3, -10.0), (0.2, 5.0))
    assert not better((0.0, -3.0), (0.0, -3.0))       # no change is no improvement
    assert violation(None, [-1.0, 0.25, 2.0]) == pytest.approx(2.25)


def test_smooth_gradient_direction_agrees_with_exact_central_differences(tmp_path):
    from seattune.optimize.problem import TuningProblem
    from seattune.optimize.smooth_objective import build_smooth_objective

    study = load_study(_study(tmp_path, "dir"))
    problem = TuningProblem(study)
    lo = np.array([v.internal_bounds[0] for v in study.variables])
    span = np.array([v.internal_bounds[1] for v in study.variables]) - lo
    x0 = np.log10([250.0, 0.005])
    obj = build_smooth_objective(problem, x0, EPS, jit=False)
    _, dJ, _, _ = obj(x0)
    smooth = dJ * span  # in the unit box: each variable scaled to [0, 1]

    def exact(x):  # to minimise, like the smooth objective (score_margin is maximised)
        return -problem.evaluate({"control.Kv": 10 ** x[0], "control.K_MR": 10 ** x[1]}).values[0]

    h = STEP
    fd = np.array([(exact(x0 + h * span * e) - exact(x0 - h * span * e)) / (2 * h) for e in np.eye(2)])
    cos = smooth @ fd / (np.linalg.norm(smooth) * np.linalg.norm(fd))
    assert cos > 0.9, (smooth, fd, cos)


@pytest.mark.slow
def test_each_level_is_recorded_and_accepted_only_if_the_exact_objective_improves(tmp_path):
    from seattune.optimize.problem import TuningProblem

    f = _study(tmp_path, "acc")
    r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path), "--gradient", "--gradient-from", "smooth", "--smoothing",
                                 f"{EPS},{EPS / 10}", "--iterations", "1", "--no-jit"])
    assert r.exit_code == 0, r.output
    assert "iteration 1" in r.output and ("accepted" in r.output or "rejected" in r.output)
    st = optuna.load_study(study_name="acc", storage=optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(tmp_path / "acc" / "journal.log"))))
    levels = [t for t in st.trials if t.user_attrs.get("origin") == "gradient"]
    assert [t.user_attrs["level_eps"] for t in levels] == [EPS, EPS / 10]  # one trial per level
    problem = TuningProblem(load_study(f))
    start = problem.evaluate({"control.Kv": 250.0, "control.K_MR": 0.005})
    current = (violation(problem, start.constraints), -start.values[0])
    # the start, the paper's design, is the study's first trial, as a black-box run records it
    assert st.trials[0].user_attrs["origin"] == "paper" and st.trials[0].params == {"control.Kv": 250.0,
                                                                                   "control.K_MR": 0.005}
    assert st.trials[0].values[0] == start.values[0]
    for t in levels:
        again = problem.evaluate(dict(t.params))  # the recorded value is the exact model's
        assert again.values[0] == t.values[0]
        cand = (violation(problem, again.constraints), -again.values[0])
        # the level's result is the best of its start and its iterates, each checked on the exact model
        iterates = [i for i in st.trials if i.user_attrs.get("origin") == "gradient-iterate"
                    and i.user_attrs["level_eps"] == t.user_attrs["level_eps"]]
        assert iterates and all(i.user_attrs["solver"] == "slsqp" for i in iterates)
        best = None
        for i in iterates:
            assert problem.evaluate(dict(i.params)).values[0] == i.values[0]
            c = (violation(problem, i.system_attrs["constraints"]), -i.values[0])
            best = c if best is None or better(c, best) else best
        assert cand == best
        assert t.user_attrs["accepted"] == better(cand, current)
        if t.user_attrs["accepted"]:
            current = cand


EPS = 0.01
STEP = 0.05


def test_the_model_with_the_smoothing_width_as_input_is_the_fixed_width_model(sn16):
    """One compiled smooth model for every level: with smoothing.eps = 0.3 it is the model built
    with smoothing = 0.3 (the same expressions, constants folded differently: the same trajectory within 1e-6)."""
    from seattune.model.system import ModelOptions, build_model
    from seattune.simulation.simulator import Simulator

    fixed = Simulator(build_model(ModelOptions(seat="semiactive", smoothing=0.3)))
    as_input = Simulator(build_model(ModelOptions(seat="semiactive", smoothing_input=True)))
    a = fixed.run(sn16).timeseries
    b = as_input.run(sn16, {"smoothing.eps": 0.3}).timeseries
    c = as_input.run(sn16, {"smoothing.eps": 3.0}).timeseries
    for ch in ("seatpan_x_m", "upper_neck_fx_n", "control_u_v"):
        np.testing.assert_allclose(b[ch], a[ch], rtol=1e-6, atol=1e-7 * np.max(np.abs(a[ch])))
    assert np.max(np.abs(c["control_u_v"] - a["control_u_v"])) > 1e-3  # the width does act


def _ad_and_differences(tmp_path, pulses: str, steps):
    """The quickstart study's four variables (control.Kv, Kp, K_MR, g_lim; log-scaled but g_lim)
    at the paper's design on ``pulses``, at the gradient path's default level: the smooth
    objective's reverse-mode gradient and, per step h (of each variable's range), central
    differences of that same objective, both in the unit box."""
    import re
    from pathlib import Path

    from seattune.optimize._runner import paper_design
    from seattune.optimize.gradient import DEFAULT_SCHEDULE
    from seattune.optimize.problem import TuningProblem
    from seattune.optimize.smooth_objective import build_smooth_objective

    text = (Path(__file__).resolve().parents[1] / "studies" / "quickstart.toml").read_text()
    f = tmp_path / "quickstart.toml"
    f.write_text(re.sub(r'(?m)^set\s*=\s*"all"', f'set = "{pulses}"', text))
    study = load_study(f)
    problem = TuningProblem(study)
    design = paper_design(study)
    x = np.array([v.to_internal(design[v.name]) for v in study.variables])
    span = np.array([v.internal_bounds[1] - v.internal_bounds[0] for v in study.variables])
    obj = build_smooth_objective(problem, x, DEFAULT_SCHEDULE[0], jit=False)
    _, dJ = obj.gradient(x)
    fds = [np.array([(obj.value(x + h * span * e) - obj.value(x - h * span * e)) / (2 * h) for e in np.eye(x.size)])
           for h in steps]
    return dJ * span, fds


def _angle_and_ratio(ad, fd):
    angle = np.degrees(np.arccos(np.clip(ad @ fd / (np.linalg.norm(ad) * np.linalg.norm(fd)), -1, 1)))
    return angle, np.linalg.norm(ad) / np.linalg.norm(fd)


def test_ad_gradient_is_the_derivative_of_the_smooth_objective_on_the_pulse_whose_tangent_exploded(tmp_path):
    """Issue 19 section 2, 'correct', on SN20, the one pulse of the 23 whose smooth tangent
    exploded at the default level (eps 0.1; ``python -m seattune.benchmarks.tangent_growth``):
    from 128 ms the controller chatters sample to sample, the loop through (14)'s quotient
    F_L / a (a a few m/s^2) having a gain of 3-6 per 0.1 ms period, and the tangent grew by
    1e15 while the trajectory stayed bounded, so AD was 1e14 times the differences and 85
    degrees off them. With the smooth command u a lag of eps x damper.tau behind the sampled
    rule (16) (model/controllers/paper.py; every loop through the plant passes through u) AD
    equals central differences of the same smooth objective to 1 degree and 1 % in size at
    three steps.

    Steps 1e-7, 1e-6, 1e-5 of each variable's range: on the occupant with the articulated spine
    the smooth objective bends within 1e-4 of Kv's range (the Kv difference falls from 0.8688
    at 1e-7 to 0.8594 at 3e-5 and 0.7988 at 1e-4, while AD gives 0.8688), so a step of 1e-4
    measures that curvature, not the derivative."""
    steps = (1e-7, 1e-6, 1e-5)
    ad, fds = _ad_and_differences(tmp_path, "SN20", steps)
    for h, fd in zip(steps, fds):
        angle, ratio = _angle_and_ratio(ad, fd)
        assert angle < 1.0 and abs(ratio - 1) < 0.01, (h, angle, ratio, ad, fd)


def test_ad_gradient_is_the_derivative_of_the_smooth_objective_at_the_default_level(tmp_path):
    """Issue 19 section 2, 'correct': at the gradient path's default level the reverse-mode
    gradient of the smooth objective equals central differences of that same objective, to 1
    degree and 1 % in size, at three steps (1e-7, 1e-6, 1e-5 of each variable's range; on the
    articulated-spine occupant the smooth objective bends within 1e-4 of Kv's range on SN16: the
    Kv difference is 1.20224 at 1e-7 and AD, 1.20015 at 3e-5, 1.17189 at 1e-4).

    Case: the quickstart study's four variables (control.Kv, Kp, K_MR, g_lim; log-scaled but
    g_lim) at the paper's design, on SN16 over the full 0.4 s (the criteria's peaks and the
    late rebound, where the tangent of the smooth model goes wrong at small eps, are all in it).
    At eps = 0.01 (the old default) AD and differences disagree by 30-60 % in Kv and K_MR at
    every step from 1e-4 to 1e-8: the smooth closed loop's tangent grows by 1e6 after 115 ms
    (results/gradient/README.md)."""
    import re
    from pathlib import Path

    from seattune.optimize._runner import paper_design
    from seattune.optimize.gradient import DEFAULT_SCHEDULE
    from seattune.optimize.problem import TuningProblem
    from seattune.optimize.smooth_objective import build_smooth_objective

    text = (Path(__file__).resolve().parents[1] / "studies" / "quickstart.toml").read_text()
    f = tmp_path / "quickstart.toml"
    f.write_text(re.sub(r'(?m)^set\s*=\s*"all"', 'set = "SN16"', text))
    study = load_study(f)
    problem = TuningProblem(study)
    design = paper_design(study)
    x = np.array([v.to_internal(design[v.name]) for v in study.variables])
    span = np.array([v.internal_bounds[1] - v.internal_bounds[0] for v in study.variables])
    eps = DEFAULT_SCHEDULE[0]
    obj = build_smooth_objective(problem, x, eps)
    _, dJ = obj.gradient(x)
    ad = dJ * span
    for h in (1e-7, 1e-6, 1e-5):
        fd = np.array([(obj.value(x + h * span * e) - obj.value(x - h * span * e)) / (2 * h) for e in np.eye(x.size)])
        angle = np.degrees(np.arccos(np.clip(ad @ fd / (np.linalg.norm(ad) * np.linalg.norm(fd)), -1, 1)))
        ratio = np.linalg.norm(ad) / np.linalg.norm(fd)
        assert angle < 1.0 and abs(ratio - 1) < 0.01, (eps, h, angle, ratio, ad, fd)


def test_ipopt_level_finds_the_analytic_minimum_in_the_unit_box():
    """The IPOPT level on a known problem: f(theta) = (theta_0 - 2)^2 + 10 (theta_1 - theta_0^2)^2
    over theta in [0, 3] x [0, 10] (the unit box scales by lo, span) has its minimum at
    (2, 4); with the upper bound of theta_0 at 1.5 it is (1.5, 2.25), on the bound."""
    import casadi as ca

    from seattune.optimize.gradient import _ipopt_level
    from seattune.optimize.smooth_objective import SmoothStudyObjective

    class Analytic:  # the SmoothStudyObjective interface the level uses: value_fn(theta, eps) -> (J, g), oracle
        theta = ca.MX.sym("theta", 2)
        eps = ca.MX.sym("eps")
        J = (theta[0] - 2) ** 2 + 10 * (theta[1] - theta[0] ** 2) ** 2 + 0 * eps
        value_fn = ca.Function("f", [theta, eps], [J, ca.MX.zeros(0)])
        oracle = SmoothStudyObjective.oracle

    for hi, expected in ((3.0, (2.0, 4.0)), (1.5, (1.5, 2.25))):
        lo, span = np.array([0.0, 0.0]), np.array([hi, 10.0])
        u, nit, status = _ipopt_level(Analytic(), None, np.array([0.2, 0.2]), lo, span, 0.1, 1.0, 200, None,
                                      lambda line: None)
        assert status == "Solve_Succeeded", status
        np.testing.assert_allclose(lo + span * u, expected, atol=1e-5)
        assert 0 < nit < 200
    import time

    lines = []
    u0 = np.array([0.2, 0.2])
    u, nit, status = _ipopt_level(Analytic(), None, u0, lo, span, 0.1, 1.0, 200, time.monotonic() - 1.0, lines.append)
    assert (status, nit) == ("time limit: not started", 0) and np.array_equal(u, u0) and "not started" in lines[-1]


@pytest.mark.slow
def test_ipopt_solver_runs_a_level_checked_on_the_exact_model(tmp_path):
    f = _study(tmp_path, "ipo")
    r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path), "--gradient", "--gradient-from", "smooth",
                                 "--smoothing", "0.1", "--iterations", "2", "--solver", "ipopt", "--no-jit"])
    assert r.exit_code == 0, r.output
    assert "eps 0.1 IPOPT: smooth objective" in r.output and ("accepted" in r.output or "rejected" in r.output)
    assert "eps 0.1 IPOPT iteration 0: smooth objective" in r.output  # the start, then each iterate
    st = optuna.load_study(study_name="ipo", storage=optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(tmp_path / "ipo" / "journal.log"))))
    (level,) = [t for t in st.trials if t.user_attrs.get("origin") == "gradient"]
    assert level.user_attrs["solver"] == "ipopt" and level.user_attrs["history"][0]["iterations"] <= 2
    r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path), "--gradient", "--solver", "ipopt"])
    assert r.exit_code != 0 and "--solver" in r.output and "only --gradient-from smooth" in r.output


def test_a_level_keeps_its_best_exact_iterate_not_its_end_point():
    """The smooth problem's minimiser may sit past an exact constraint where an earlier iterate was
    feasible and better: maximise x subject to x <= 2.5, iterates x = 2.0, 2.4, 2.8, 3.2 (the
    last two infeasible). The best is x = 2.4; each point is evaluated and recorded once."""
    from types import SimpleNamespace

    from seattune.optimize.gradient import ExactIterates

    evaluated = []

    class Problem:
        def evaluate(self, design):
            evaluated.append(design["x"])
            return SimpleNamespace(values=(design["x"],), constraints=[design["x"] - 2.5])

    checked = ExactIterates(Problem(), lambda u: {"x": 4.0 * float(u[0])}, -1.0, np.array([0.25]))
    assert checked.best is None
    records = []
    for k, u in enumerate((0.5, 0.6, 0.7, 0.8, 0.8, 0.25), start=1):
        checked.check(np.array([u]), k, lambda *a: records.append(a))
    u, cand, ev, at = checked.best
    assert (float(u[0]), cand, ev.values[0], at) == (0.6, (0.0, -2.4), 2.4, "iterate 2")
    assert evaluated == [2.0, 2.4, 2.8, 3.2] and len(records) == 4 and checked.count == 4  # not the start


def test_ipopt_stops_at_its_first_iterate_once_a_stop_signal_has_come():
    """The iteration callback never raises through IPOPT: a stop signal noted by the handler
    (``_signals``) makes it return 1, and IPOPT stops at iteration 0 (User_Requested_Stop)."""
    import signal

    import casadi as ca

    from seattune.optimize import _signals
    from seattune.optimize.gradient import _ipopt_level
    from seattune.optimize.smooth_objective import SmoothStudyObjective

    class Analytic:
        theta = ca.MX.sym("theta", 2)
        eps = ca.MX.sym("eps")
        J = (theta[0] - 2) ** 2 + 10 * (theta[1] - theta[0] ** 2) ** 2 + 0 * eps
        value_fn = ca.Function("f", [theta, eps], [J, ca.MX.zeros(0)])
        oracle = SmoothStudyObjective.oracle

    lines = []
    _signals._state["signum"] = signal.SIGTERM
    try:
        u, nit, status = _ipopt_level(Analytic(), None, np.array([0.2, 0.2]), np.zeros(2), np.array([3.0, 10.0]),
                                      0.1, 1.0, 200, None, lines.append, on_iterate=lambda u, k: pytest.fail("checked"))
    finally:
        _signals._state["signum"] = None
    assert (status, nit) == ("User_Requested_Stop", 0)
    np.testing.assert_allclose(u, [0.2, 0.2])
