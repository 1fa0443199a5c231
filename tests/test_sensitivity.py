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
