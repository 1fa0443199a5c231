"""Objectives that rank designs (score + margin), the study's protocol, and the report of the
paper's design against the best (issue #11 sections 1-2)."""

from __future__ import annotations

import re

import optuna
import pytest
from click.testing import CliRunner

from conftest import small_study_text
from seattune.cli import cli
from seattune.errors import InputError
from seattune.optimize.problem import TuningProblem
from seattune.optimize.study import load_study
from seattune.scoring.euroncap import percent_of_capping, score
from seattune.simulation.batch import PulseEvaluation

# Inside every capping limit of both kaya2024 sets (as in test_scoring.GOOD)
GOOD = {"NIC": 5.0, "Nkm": 0.1, "vr": 1.0, "Fsh_pos": 10.0, "Fsh_neg": 50.0, "Ftn": 100.0,
        "MyU": 5.0, "FshL": 100.0, "MyL": 5.0, "T1a": 8.0, "HrCt": 60.0, "NDI_neg": 1.0,
        "NDI_pos": 1.0, "xsp_max_cm": 5.0, "xsb_max_cm": 20.0, "seatback_rot_max_deg": 20.0}


def _study(tmp_path, objective='kind = "score"', extra="", pulses="SN16,TR24", n=3, name="obj"):
    text = small_study_text(name, n, pulses=pulses).replace('kind = "score"', objective) + extra
    f = tmp_path / f"{name}.toml"
    f.write_text(text)
    return load_study(f)


def _ev(problem, name, limits, crit):
    lim = problem.protocol.limit_sets[limits]
    return PulseEvaluation(name, None, 16.0, limits, crit, score(crit, lim).as_dict(), percent_of_capping(crit, lim))


def test_score_plus_hpl_margin_by_hand(tmp_path):
    study = _study(tmp_path, 'kind = "score_margin"')
    problem = TuningProblem(study)
    assert study.objectives[0].label == "score_plus_hpl_margin" and study.objectives[0].margin_weight == 0.1
    # SN16 (medium): all below HPL, 3 points; margin (11-4.5)/13 + (30-10)/160 + (360-165)/390
    # = 0.5 + 0.125 + 0.5 = 1.125
    sn16 = _ev(problem, "SN16", "medium", dict(GOOD, NIC=4.5, Fsh_pos=10.0, Ftn=165.0))
    # TR24 (high): NIC 18 on the scale (0.5 points, no margin), Fsh_pos at HPL (1, no margin),
    # Ftn 320: 1 point, margin (470-320)/300 = 0.5 -> 2.5 points, margin 0.5
    tr24 = _ev(problem, "TR24", "high", dict(GOOD, NIC=18.0, Fsh_pos=30.0, Ftn=320.0))
    ev = problem.evaluation_of([sn16, tr24])
    assert ev.values[0] == pytest.approx((3.0 + 2.5) / 2 + 0.1 * (1.125 + 0.5) / 2)
    # the margin is at most one band per criterion: far below the HPL counts as 1
    far = _ev(problem, "SN16", "medium", dict(GOOD, NIC=4.5, Fsh_pos=-1000.0, Ftn=165.0))
    assert problem.margin(study.objectives[0], far) == pytest.approx(0.5 + 1.0 + 0.5)
    # a capped pulse scores 0 and has no margin
    capped = _ev(problem, "SN16", "medium", dict(GOOD, NIC=4.5, vr=6.0))
    assert problem.evaluation_of([capped, tr24]).values[0] == pytest.approx(2.5 / 2 + 0.1 * 0.5 / 2)
    # where the score ties (both 3.0), the margin ranks: lower NIC is better
    lower = problem.evaluation_of([_ev(problem, "SN16", "medium", dict(GOOD, NIC=3.0)), tr24]).values[0]
    higher = problem.evaluation_of([_ev(problem, "SN16", "medium", dict(GOOD, NIC=9.0)), tr24]).values[0]
    assert lower - higher == pytest.approx(0.1 * (6.0 / 13) / 2)


def test_score_plus_capping_margin_by_hand(tmp_path):
    study = _study(tmp_path, 'kind = "score_margin"\nmargin = "capping"\nmargin_weight = 0.5', pulses="SN16")
    problem = TuningProblem(study)
    crit = dict(GOOD)
    pct = percent_of_capping(crit, problem.protocol.limit_sets["medium"])
    # medium: 11 capping limits; the mean percentage by hand from GOOD
    by_hand = (100 * 5 / 27 + 100 * 0.1 / 0.69 + 100 * 1 / 5.2 + 100 * 10 / 290 + 100 * 50 / 360 + 100 * 100 / 900
               + 100 * 5 / 30 + 100 * 100 / 360 + 100 * 5 / 30 + 100 * 8 / 15.55 + 100 * 60 / 92) / 11
    assert sum(pct.values()) / len(pct) == pytest.approx(by_hand)
    ev = problem.evaluation_of([_ev(problem, "SN16", "medium", crit)])
    assert ev.values[0] == pytest.approx(3.0 + 0.5 * 3.0 * (1 - by_hand / 100))


def test_study_chooses_its_protocol(tmp_path):
    study = _study(tmp_path, extra='\n[scoring]\nprotocol = "euroncap2026"\n')
    problem = TuningProblem(study)
    assert study.protocol == "euroncap2026" and problem.protocol.limit_sets["high"].max_points == 1.5
    # the seatback-rotation constraint applies where the protocol has a seatback rule (high set)
    sn16 = _ev(problem, "SN16", "medium", dict(GOOD, seatback_rot_max_deg=40.0))
    tr24 = _ev(problem, "TR24", "high", dict(GOOD, seatback_rot_max_deg=25.0))
    ev = problem.evaluation_of([sn16, tr24])
    assert ev.constraints[1] == pytest.approx(25.0 - 32.0) and ev.values[0] == pytest.approx(1.5)
    # joint cap of the 2026 protocol: T1 and T-HRC(start) both over caps TR24 -> one capped pulse
    both = _ev(problem, "TR24", "high", dict(GOOD, T1a=18.0, HrCt=95.0))
    ev = problem.evaluation_of([sn16, both])
    assert ev.constraints[2] == pytest.approx(1 - 0.5) and ev.values[0] == pytest.approx(0.75)
    # a protocol file beside the study file, by relative path
    from importlib import resources

    (tmp_path / "mine.toml").write_bytes((resources.files("seattune.scoring") / "limits" / "euroncap2026.toml").read_bytes())
    assert _study(tmp_path, extra='\n[scoring]\nprotocol = "mine.toml"\n').protocol == str((tmp_path / "mine.toml").resolve())


@pytest.mark.parametrize("extra, fragment", [
    ('\n[scoring]\nprotocol = "jncap"\n', "scoring.protocol"),
    ('\n[scoring]\nprotocol = "missing.toml"\n', "no such file"),
    ('\n[scoring]\nprotocols = "kaya2024"\n', "scoring"),
])
def test_bad_scoring_table_names_the_key(tmp_path, extra, fragment):
    with pytest.raises(InputError, match=fragment) as err:
        _study(tmp_path, extra=extra)
    assert "obj.toml" in str(err.value)


@pytest.mark.parametrize("objective, fragment", [
    ('kind = "score_margin"\nmargin = "nic"', "objectives[0].margin"),
    ('kind = "score_margin"\nmargin_weight = -1.0', "objectives[0].margin_weight"),
    ('kind = "score"\nmargin = "hpl"', "objectives[0].margin"),
])
def test_bad_margin_names_the_key(tmp_path, objective, fragment):
    with pytest.raises(InputError) as err:
        _study(tmp_path, objective)
    assert fragment in str(err.value) and "obj.toml" in str(err.value)


def test_tune_reports_an_infeasible_paper_design_and_by_how_much(tmp_path):
    """Stroke limit 1 cm on SN16: the paper's design violates it by its stroke - 1 cm."""
    f = tmp_path / "tight.toml"
    f.write_text(small_study_text("tight", 2, pulses="SN16") + "\n[constraints]\nmax_seatpan_stroke_cm = 1.0\n")
    r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path)])
    assert r.exit_code == 0, r.output
    st = optuna.load_study(study_name="tight", storage=_journal(tmp_path / "tight" / "journal.log"))
    stroke = st.trials[0].user_attrs["pulses"]["criteria"]["SN16"]["xsp_max_cm"]
    assert stroke > 1.0 and st.trials[0].user_attrs["violations"] == {"seatpan_stroke_cm": pytest.approx(stroke - 1.0)}
    assert re.search(rf"paper's parameters \(trial 0\).*\n  INFEASIBLE \(seat-pan stroke over by {stroke - 1:.3g} cm\)",
                     r.output), r.output
    assert "INFEASIBLE" in st.user_attrs["paper_design"]
    r = CliRunner().invoke(cli, ["status", str(f), "--results", str(tmp_path)])
    assert f"over by {stroke - 1:.3g} cm" in r.output


def test_tune_compares_the_best_with_the_paper_per_criterion(tmp_path):
    f = tmp_path / "cmp.toml"
    f.write_text(small_study_text("cmp", 4, pulses="SN16", method="cmaes").replace('kind = "score"',
                                                                                   'kind = "score_margin"'))
    r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path)])
    assert r.exit_code == 0, r.output  # cmaes works from the package's dependencies
    st = optuna.load_study(study_name="cmp", storage=_journal(tmp_path / "cmp" / "journal.log"))
    feas = [t for t in st.trials if t.user_attrs.get("feasible")]
    best = max(feas, key=lambda t: t.value)
    paper = st.trials[0]
    if best.number == 0:
        assert "no trial beats it" in r.output
        return
    assert f"best feasible: trial {best.number}" in r.output
    assert f"{best.value:.5g} against {paper.value:.5g}" in r.output
    nic = [ln for ln in r.output.splitlines() if ln.split()[:2] == ["SN16", "NIC"]]
    p_nic = paper.user_attrs["pulses"]["criteria"]["SN16"]["NIC"]
    b_nic = best.user_attrs["pulses"]["criteria"]["SN16"]["NIC"]
    assert nic and f"{p_nic:.4g}" in nic[0] and f"{b_nic:.4g}" in nic[0] and f"{b_nic - p_nic:+.3g}" in nic[0]


def _journal(path):
    from seattune.optimize._runner import open_storage

    return open_storage(str(path))
