"""The trust region on the exact model (optimize/trust_region.py): it finds the known solution of
an analytic constrained problem from an infeasible start, never keeps a step the exact merit
rejects, and on a study records every exact evaluation and descends."""

from __future__ import annotations

import numpy as np
import optuna
import pytest
from click.testing import CliRunner

from conftest import small_study_text
from seattune.cli import cli
from seattune.optimize.study import load_study
from seattune.optimize.trust_region import PENALTY, OutOfTime, minimise


def _quadratic(log=None):
    """min (u0 - 0.8)^2 + (u1 - 0.3)^2 s.t. u0 + u1 <= 0.9: the solution is the projection of
    (0.8, 0.3) on the line, (0.7, 0.2), with f = 0.02."""
    def fun(u, kind, attrs):
        if log is not None:
            log.append((kind, np.array(u)))
        return (u[0] - 0.8) ** 2 + (u[1] - 0.3) ** 2, [u[0] + u[1] - 0.9]
    return fun


def test_finds_the_analytic_solution_from_an_infeasible_start():
    r = minimise(_quadratic(), [0.95, 0.6], step=0.005, max_iterations=60)
    assert r.constraints[0] <= 1e-9  # feasible (the constraint is linear: the LP step meets it exactly)
    np.testing.assert_allclose(r.u, [0.7, 0.2], atol=0.02)
    assert r.f == pytest.approx(0.02, abs=0.005)


def test_accepted_points_lower_the_exact_merit_and_rejected_ones_are_not_kept():
    seen = []

    def echo(it, u, f, c, accepted, line):
        seen.append((it, accepted, f + PENALTY * max(c[0], 0.0) if c is not None else np.inf))

    minimise(_quadratic(), [0.95, 0.6], step=0.005, max_iterations=30, echo=echo)
    kept = [m for it, acc, m in seen[:-1] if acc]  # the last line is the summary
    assert all(b < a for a, b in zip(kept, kept[1:])), kept


def test_a_point_that_cannot_be_simulated_is_never_kept_and_the_radius_shrinks():
    base = _quadratic()
    calls = []

    def fun(u, kind, attrs):  # every step beyond the start blows up; the probes do not
        calls.append((kind, attrs.get("radius"), np.array(u)))
        if kind == "point" and attrs["iteration"] > 0:
            return None
        return base(u, kind, attrs)

    r = minimise(fun, [0.5, 0.5], step=0.02, max_iterations=4)
    radii = [rad for kind, rad, _ in calls if kind == "point"]
    # halved on each rejection; below the step (0.02) the step halves and the region restarts at 4 steps
    assert radii == [0.1, 0.1, 0.05, 0.025, 0.04]
    kept_from = [u for kind, _, u in calls if kind == "probe"] + [np.array([0.5, 0.5])]
    assert any(np.array_equal(r.u, u) for u in kept_from)  # where it ends was evaluated (a probe)
    assert np.isfinite(r.merit)


def test_out_of_time_ends_at_the_last_accepted_point():
    n = [0]

    def fun(u, kind, attrs):
        n[0] += 1
        if n[0] > 12:
            raise OutOfTime
        return _quadratic()(u, kind, attrs)

    r = minimise(fun, [0.95, 0.6], step=0.005, max_iterations=50)
    assert r.message == "time limit" and np.isfinite(r.merit)


@pytest.mark.slow
def test_tune_gradient_records_every_exact_evaluation_and_descends(tmp_path):
    from seattune.optimize.problem import TuningProblem

    text = small_study_text("tr", 2, parameters=("control.Kv", "control.K_MR"))
    f = tmp_path / "tr.toml"
    f.write_text(text.replace('kind = "score"', 'kind = "capping_percent"'))
    r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path), "--gradient", "--iterations", "3"])
    assert r.exit_code == 0, r.output
    assert "start (model defaults" in r.output and "iteration 1:" in r.output
    assert "gradient-based result added as trial" in r.output
    st = optuna.load_study(study_name="tr", storage=optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(tmp_path / "tr" / "journal.log"))))
    origins = [t.user_attrs["origin"] for t in st.trials]
    # the start, the paper's design, is the study's paper trial (reports compare against it)
    assert origins.count("gradient-probe") >= 4 and origins[0] == "paper"
    problem = TuningProblem(load_study(f))
    points = [t for t in st.trials if t.user_attrs["origin"] in ("paper", "gradient")]
    kept = [t.values[0] for t in points if t.user_attrs.get("accepted", True)]
    assert all(b <= a for a, b in zip(kept, kept[1:]))  # capping_percent is minimised; all feasible here
    for t in points[:2]:
        assert problem.evaluate(dict(t.params)).values[0] == t.values[0]  # the exact model's values


@pytest.mark.slow
def test_a_second_gradient_run_continues_and_hybrid_starts_from_a_black_box_trial(tmp_path):
    text = small_study_text("again", 3, parameters=("control.Kv", "control.K_MR"))
    f = tmp_path / "again.toml"
    f.write_text(text.replace('kind = "score"', 'kind = "capping_percent"'))
    args = ["tune", str(f), "--results", str(tmp_path)]
    assert CliRunner().invoke(cli, args + ["--gradient", "--iterations", "1"]).exit_code == 0
    st = optuna.load_study(study_name="again", storage=optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(tmp_path / "again" / "journal.log"))))
    kept = [t for t in st.trials if t.user_attrs["origin"] in ("paper", "gradient") and t.user_attrs["accepted"]]
    last = min(kept, key=lambda t: t.value)  # capping_percent is minimised; all feasible here
    r = CliRunner().invoke(cli, args + ["--gradient", "--iterations", "1"])
    assert r.exit_code == 0 and f"start (trial {last.number}, where the last gradient run got to)" in r.output, r.output
    r = CliRunner().invoke(cli, args + ["--n-trials", str(len(st.trials) + 3)])  # three black-box trials
    assert r.exit_code == 0, r.output
    st = optuna.load_study(study_name="again", storage=optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(tmp_path / "again" / "journal.log"))))
    box = [t for t in st.trials if t.user_attrs.get("origin") not in ("gradient", "gradient-probe")]
    best = min((t for t in box if t.user_attrs.get("feasible")), key=lambda t: t.value)
    r = CliRunner().invoke(cli, args + ["--hybrid", "--iterations", "1"])
    assert r.exit_code == 0 and f"start (best black-box trial {best.number})" in r.output, r.output
