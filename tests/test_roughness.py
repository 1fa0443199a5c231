"""The roughness diagnosis (benchmarks/roughness.py): its line summary, the per-site switches
and the smooth variants of the criteria and the score, each against an analytic value, and its
exact objective against the evaluation path (batch.evaluate_pulse + the score_margin rule)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from seattune.benchmarks import roughness as R
from seattune.model._smooth import SWITCH_SITES, Switches
from seattune.model.controllers import paper
from seattune.model.system import ModelOptions, build_model, model_parameters

P = {p.name: p.default for p in model_parameters("semiactive")}


def test_line_summary_of_a_known_sequence():
    s = R.line_summary([0.0, 1.0, 0.5, 2.0])
    assert s["tv"] == pytest.approx(3.0)
    assert s["net"] == pytest.approx(2.0)
    assert s["tv_over_net"] == pytest.approx(1.5)
    assert s["sign_changes"] == 2
    assert s["max_jump"] == pytest.approx(1.5)
    monotone = R.line_summary(np.geomspace(1, 10, 9))
    assert monotone["tv_over_net"] == pytest.approx(1.0) and monotone["sign_changes"] == 0


def test_a_switch_site_is_smoothed_alone():
    sw = Switches(0.0, sites={"damper_sign": 1.0})
    F_c, F_mr = 600.0, 50.0
    # (16) with sgn(F_MR) -> tanh(F_MR / 100 N) at that site only; the clip stays exact
    expected = min(max(P["control.K_MR"] * (F_c - F_mr) * math.tanh(0.5), P["damper.u_min"]), P["damper.u_max"])
    assert float(paper.damper_voltage(P, F_c, F_mr, sw)) == pytest.approx(expected, rel=1e-12)
    assert float(paper.damper_voltage(P, F_c, F_mr, Switches(0.0))) == pytest.approx(
        min(P["control.K_MR"] * (F_c - F_mr), P["damper.u_max"]))
    assert sw.site("held") is sw and sw.site("held").exact
    assert not sw.site("damper_sign").exact
    with pytest.raises(ValueError, match="unknown switch site 'nope'"):
        sw.site("nope")
    with pytest.raises(ValueError, match="unknown switch site"):
        Switches(0.0, sites={"nope": 1.0})


def test_switch_eps_is_a_separate_structure_and_checked():
    plain = build_model(ModelOptions(seat="semiactive"))
    sited = build_model(ModelOptions(seat="semiactive", switch_eps=(("held", 1.0),)))
    assert plain.structure_hash() != sited.structure_hash()
    with pytest.raises(ValueError, match="switch_eps"):
        ModelOptions(seat="semiactive", switch_eps=(("held", 0.0),))
    assert set(SWITCH_SITES) >= {"akpc", "held", "damper_sign", "contact"}


def test_smooth_time_max_and_smooth_sliding_scale_analytic():
    b = R.SmoothTimeMax(0.5)
    assert b.max(np.array([3.0, 3.0]), 2.0) == pytest.approx(3.0 + 1.0 * math.log(2))  # T = 1
    assert b.max(np.array([0.0, -100.0]), 1.0) == pytest.approx(0.0, abs=1e-12)
    s = R.SmoothSlidingScale(1e-6)
    assert [s.clip01(x, 0.1) for x in (-0.3, 0.4, 1.7)] == pytest.approx([0.0, 0.4, 1.0], abs=1e-6)
    w = R.SmoothSlidingScale(1.0).clip01(0.0, 0.1)   # at the kink: 0.1 ln 2 - 0.1 softplus(-10)
    assert w == pytest.approx(0.1 * math.log(2) - 0.1 * math.log1p(math.exp(-10)), rel=1e-9)


def test_exact_variant_objective_is_the_evaluations(tmp_path):
    from seattune.pulses.library import get_pulse
    from seattune.scoring.euroncap import hpl_margin
    from seattune.simulation.batch import evaluate_pulse

    scan = R.LineScan("studies/quickstart.toml", "SN16")
    rows = scan.run("control.Kv", [300.0], [R.variants(1.0)["exact"], R.variants(1.0)["smooth_score"]], echo=lambda s: None)
    from seattune.simulation.simulator import SimulationOptions

    # the benchmark's "exact" variant is the 1 ms model its committed tables were measured on
    ev = evaluate_pulse("semiactive", {"control.Kv": 300.0}, get_pulse("SN16"), protocol=scan.study.protocol,
                        options=SimulationOptions(control_period_s=R.Variant("exact").control_period_s))
    lim = scan.protocol.limit_sets[ev.limits]
    expected = ev.score["points"] + (0.0 if ev.score["capped"] else 0.1 * hpl_margin(ev.criteria, lim))
    assert rows["exact"][0]["objective"] == pytest.approx(expected, rel=1e-12)
    assert rows["exact"][0]["SN16.NIC"] == pytest.approx(ev.criteria["NIC"], rel=1e-12)
    assert rows["smooth_score"][0]["SN16.NIC"] == rows["exact"][0]["SN16.NIC"]  # same runs


def test_cli_rejects_an_unknown_variant(capsys):
    assert R.main(["--variants", "exact,bogus", "--out", "unused"]) == 2
    err = capsys.readouterr().err
    assert "--variants" in err and "bogus" in err


def test_variants_combine_with_plus():
    table = R.variants(1.0)
    v = R.combined(table, "control_0.1ms+smooth_held+smooth_score")
    assert v.control_period_s == 1e-4 and v.sites == (("held", 1.0),) and v.score_eps == 1.0 and v.time_max_eps == 0
    assert v.simulation != table["exact"].simulation
