"""Sensitivities: AD through the smooth model against central differences of the exact model."""

from __future__ import annotations


import pytest
from click.testing import CliRunner

from seattune.cli import cli

# under pytest-xdist on one worker with the other tests of the smooth model (group "smooth"):
# its compiled steps and CFC filter functions are built once in that process (lru caches)
pytestmark = pytest.mark.xdist_group("smooth")


@pytest.mark.slow
def test_ad_sensitivities_match_exact_central_differences_where_resolvable(sn16):
    from seattune.optimize.sensitivity import sensitivities

    checked = ("control.Kv", "control.K_MR", "occupant.head.mass")
    rows = sensitivities("semiactive", {}, [sn16], check_parameters=checked)
    by = {(r.quantity, r.parameter): r for r in rows}
    assert len({r.parameter for r in rows}) > 50  # every model and controller parameter
    for q in ("NIC", "Ftn"):
        for prm in checked:
            r = by[(q, prm)]
            assert r.resolvable, (q, prm, r)
            assert r.normalised == pytest.approx(r.exact_normalised, rel=0.25, abs=2e-3), (q, prm, r)
    # normalisation by hand: (dy/dp) p / y
    r = by[("NIC", "occupant.head.mass")]
    assert r.normalised == pytest.approx(r.derivative * r.parameter_value / r.value, rel=1e-12)
    # the smooth values at the documented eps are those of the exact model to a few percent
    assert by[("NIC", "control.Kv")].value == pytest.approx(by[("NIC", "control.Kv")].exact_value, rel=0.05)
    # SN16 is taken at the smallest smoothing, where its AD passes the self-check
    assert {r.eps for r in rows} == {0.01} and all(r.ad_checked for r in rows)


@pytest.mark.slow
def test_a_severe_pulse_whose_ad_blows_up_at_the_smallest_smoothing_is_taken_at_the_next():
    """TR24 at eps 0.01: the AD of the head's rebound velocity is 3e21 % per % where the smooth
    model's own central differences are of order 1 (the closed loop's tangent grows without
    bound). The self-check sees it; at 0.03 the pulse passes and every sensitivity is below 100 %
    per %."""
    import numpy as np

    from seattune.optimize import sensitivity as S
    from seattune.pulses import resolve_pulses
    from seattune.scoring.euroncap import load_protocol
    from seattune.simulation.batch import evaluate_pulses

    proto = load_protocol("kaya2024")
    tr24 = resolve_pulses("TR24")[0]
    limits = evaluate_pulses("semiactive", {}, [tr24], protocol=proto)[0].limits
    first = S._pulse_sensitivity("semiactive", None, {}, tr24, limits, proto, (0.01,), True)
    assert not first["passed"] and not first["quantity_ok"][S.CRITERIA.index("vr")]
    assert abs(first["jacobian"][S.CRITERIA.index("vr")] @ np.ones(first["jacobian"].shape[1])) > 1e10
    taken = S._pulse_sensitivity("semiactive", None, {}, tr24, limits, proto, (0.01, 0.03), True)
    assert taken["eps"] == 0.03 and taken["passed"] and taken["quantity_ok"].all()  # the first level that passes
    model = S._smooth_model("semiactive", None)
    p0 = np.array(model.parameter_set({"smoothing.eps": 0.03}).vector())[: taken["jacobian"].shape[1]]
    normalised = taken["jacobian"] * p0 / taken["values"][:, None]  # % per %, every quantity and parameter
    assert np.abs(normalised[np.isfinite(normalised)]).max() < 100


def test_the_self_check_passes_a_true_derivative_and_fails_a_wrong_or_blown_up_one():
    """Analytic: f(p) = (p0 p1, p1^2, sin p2); its Jacobian passes, the same Jacobian with one
    entry twice its value, or one blown up to 1e30, or NaN, fails in that quantity only."""
    import numpy as np

    from seattune.optimize.sensitivity import _check_direction, _self_check

    def f(p):
        return np.array([p[0] * p[1], p[1] ** 2, np.sin(p[2])])

    p0 = np.array([1.5, -2.0, 0.7])
    J = np.array([[p0[1], p0[0], 0.0], [0.0, 2 * p0[1], 0.0], [0.0, 0.0, np.cos(p0[2])]])
    d = _check_direction(p0)
    good = _self_check(f, p0, d, f(p0), J @ d)
    assert good["passed"] and good["quantity_ok"].all()
    for row, bad_value in ((0, 2.0 * J[0, 0]), (1, 1e30), (2, np.nan)):
        K = J.copy()
        K[row, row] = bad_value
        bad = _self_check(f, p0, d, f(p0), K @ d)
        assert not bad["passed"] and list(bad["quantity_ok"]) == [i != row for i in range(3)]


def test_sensitivity_command_bad_params_file_is_a_one_line_error(tmp_path):
    bad = tmp_path / "p.toml"
    bad.write_text('"control.Kv" = -5.0\n')
    r = CliRunner().invoke(cli, ["sensitivity", "--seat", "semiactive", "--params", str(bad), "--pulses", "SN16",
                                 "--out", str(tmp_path / "s")])
    assert r.exit_code == 2 and "control.Kv" in r.output and "p.toml" in r.output, r.output


def _row(parameter, normalised, exact, resolvable, quantity="objective", pulse="weighted"):
    from seattune.optimize.sensitivity import Row

    return Row(quantity, pulse, parameter, "-", 1.0, 1.0, 1.0, normalised, normalised, exact, resolvable)


def test_agreement_follows_its_rule():
    """agree: resolvable and within 20 % (+1e-3); disagree: resolvable and further; unresolved:
    the 1 % and 2 % differences disagree; unchecked: no exact value."""
    from seattune.optimize.sensitivity import agreement

    assert agreement(_row("a", 0.11, 0.10, True)) == "agree"
    assert agreement(_row("a", 0.13, 0.10, True)) == "disagree"
    assert agreement(_row("a", 0.10, 0.10, False)) == "unresolved"
    assert agreement(_row("a", 0.10, float("nan"), False)) == "unchecked"


def test_ranked_figure_is_scaled_by_the_bars_not_by_unresolvable_noise():
    """An unresolvable exact value 20 times the largest bar does not set the axis: it spans the
    bars and the resolvable exact values (with a margin), and the rows say their check."""
    import matplotlib

    matplotlib.use("Agg")
    from seattune.optimize.sensitivity import CRITERIA, plot_ranked

    rows = [_row("p.big", -0.05, -0.048, True), _row("p.noisy", 0.02, -1.0, False), _row("p.off", 0.01, 0.03, True)]
    rows += [_row(r.parameter, r.normalised, r.exact_normalised, r.resolvable, quantity=c, pulse="SN16")
             for r in rows[:3] for c in CRITERIA]
    fig = plot_ranked(rows, "constructed")
    ax = fig.axes[0]
    lo, hi = ax.get_xlim()
    assert -0.06 < lo < -0.05 and 0.03 < hi < 0.04
    labels = {t.get_text(): t.get_color() for t in ax.get_yticklabels()}
    assert labels == {"p.big": "black", "p.noisy [exact unresolved]": "0.45", "p.off [AD != exact]": "tab:red"}


@pytest.mark.slow
def test_worker_processes_give_the_single_process_sensitivities():
    """--n-jobs 2 spreads the pulses over two processes, a task each; the rows are those of one
    process, in the same order, bit for bit."""
    from seattune.optimize.sensitivity import sensitivities
    from seattune.pulses import resolve_pulses

    pulses = resolve_pulses("SN9,SN13")
    key = lambda rows: [(r.quantity, r.pulse, r.parameter, r.derivative, r.eps, r.ad_checked) for r in rows]
    assert key(sensitivities("semiactive", {}, pulses, check_exact=False, n_jobs=2)) == \
        key(sensitivities("semiactive", {}, pulses, check_exact=False, n_jobs=1))


def test_an_output_folder_that_cannot_be_created_is_refused_before_any_run(tmp_path):
    """--out inside a regular file could only fail at the end (466 s on all pulses): refused at once."""
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    r = CliRunner().invoke(cli, ["sensitivity", "--pulses", "SN16", "--out", str(blocker / "sub")])
    assert r.exit_code == 2 and "--out" in r.output and "not a folder" in r.output, r.output
    assert not (blocker.parent / "sub").exists()


def test_the_csv_says_each_rows_check_apart_from_resolvable(tmp_path):
    """exact_resolvable is False both for unresolvable and for absent exact differences; the
    check column tells them apart (agreement's verdict)."""
    import csv

    import matplotlib

    matplotlib.use("Agg")
    from seattune.optimize.sensitivity import CRITERIA, write_outputs

    rows = [_row("p.big", -0.05, -0.048, True), _row("p.noisy", 0.02, -1.0, False),
            _row("p.none", 0.01, float("nan"), False)]
    rows += [_row(r.parameter, r.normalised, r.exact_normalised, r.resolvable, quantity=c, pulse="SN16")
             for r in rows[:3] for c in CRITERIA]
    write_outputs(rows, tmp_path, "constructed")
    got = {(r["quantity"], r["parameter"]): (r["exact_resolvable"], r["check"])
           for r in csv.DictReader(open(tmp_path / "sensitivities.csv"))}
    assert got[("objective", "p.big")] == ("True", "agree")
    assert got[("objective", "p.noisy")] == ("False", "unresolved")
    assert got[("objective", "p.none")] == ("False", "unchecked")
