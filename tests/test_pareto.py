"""Fronts compared with fronts, hypervolume against a fixed reference and its history (constructed
data with known answers; no simulation)."""

from types import SimpleNamespace

import numpy as np
import pytest

from seattune.optimize.pareto import (
    attained,
    compare_fronts,
    converged,
    default_reference,
    hypervolume_2d,
    hypervolume_history,
    improvement_curve,
    overlap,
)


def test_attained_staircase_and_linear_on_a_constructed_front():
    front = np.array([[4.0, 3.0], [1.0, 10.0], [2.0, 6.0], [3.0, 8.0]])  # (3, 8) is dominated by (2, 6)
    x = np.array([0.5, 1.0, 1.5, 2.0, 3.9, 4.0, 10.0])
    st = attained(front, x)
    assert np.isnan(st[0]) and st[1:].tolist() == [10.0, 10.0, 6.0, 6.0, 3.0, 3.0]
    lin = attained(front, x, "linear")
    assert np.isnan(lin[0]) and np.isnan(lin[-1])  # no extrapolation beyond the front's points
    assert lin[1:6].tolist() == pytest.approx([10.0, 8.0, 6.0, 6.0 - 1.9 * 1.5, 3.0])
    with pytest.raises(ValueError):
        attained(front, x, "cubic")


def test_parallel_fronts_save_a_constant_amount_where_they_overlap():
    xb = np.arange(0.0, 11.0)
    xc = np.arange(2.0, 13.0)
    baseline = np.c_[xb, 20.0 - xb]
    candidate = np.c_[xc, 17.0 - xc]  # 3 lower at every x
    for how in ("staircase", "linear"):
        r = compare_fronts(baseline, candidate, interpolation=how)
        assert r["overlap"] == (2.0, 10.0)
        assert [row["level"] for row in r["levels"]] == pytest.approx([2, 4, 6, 8, 10])
        assert [row["improvement"] for row in r["levels"]] == pytest.approx([3.0] * 5)
        assert [row["improvement_percent"] for row in r["levels"]] == pytest.approx(
            [100 * 3 / (20 - x) for x in (2, 4, 6, 8, 10)])
        assert r["median"]["improvement_median"] == pytest.approx(3.0)
    # at equal second objective: x_b = 20 - y, x_c = 17 - y over y in [10, 15]
    r = compare_fronts(baseline, candidate, along=1, interpolation="linear")
    assert r["overlap"] == (10.0, 15.0)
    assert [row["improvement"] for row in r["levels"]] == pytest.approx([3.0] * 5)
    assert r["levels"][0]["baseline"] == pytest.approx(10.0) and r["levels"][0]["candidate"] == pytest.approx(7.0)


def test_diverging_fronts_largest_and_median_saving():
    baseline = np.array([[0.0, 20.0], [10.0, 10.0]])  # y = 20 - x
    candidate = np.array([[0.0, 20.0], [10.0, 5.0]])  # y = 20 - 1.5 x: saves 0.5 x
    r = compare_fronts(baseline, candidate, interpolation="linear", grid=1001)
    assert r["largest"]["level"] == pytest.approx(10.0) and r["largest"]["improvement"] == pytest.approx(5.0)
    assert r["largest"]["improvement_percent"] == pytest.approx(50.0)
    assert r["median"]["improvement_median"] == pytest.approx(2.5)
    assert r["median"]["level"] == pytest.approx(5.0)
    xs, d, pct = improvement_curve(baseline, candidate, interpolation="linear", grid=11)
    assert d == pytest.approx(0.5 * xs) and pct == pytest.approx(100 * 0.5 * xs / (20 - xs))


def test_staircase_is_what_the_trials_attain_linear_is_not():
    baseline = np.array([[0.0, 10.0], [10.0, 0.0]])
    candidate = np.array([[4.0, 4.0], [6.0, 3.0]])
    st = compare_fronts(baseline, candidate, levels=3)
    lin = compare_fronts(baseline, candidate, levels=3, interpolation="linear")
    assert st["overlap"] == lin["overlap"] == (4.0, 6.0)
    # staircase: the baseline attains 10 until its next trial at x = 10, the candidate 4 until x = 6
    assert [row["improvement"] for row in st["levels"]] == pytest.approx([6.0, 6.0, 7.0])
    # linear: a straight line through the baseline's two trials (6, 5, 4 at x = 4, 5, 6)
    assert [row["improvement"] for row in lin["levels"]] == pytest.approx([2.0, 1.5, 1.0])


def test_fronts_that_do_not_overlap_say_so():
    from seattune.optimize.front_against_front import comparison_rows, coverage_text

    baseline = np.array([[0.0, 5.0], [1.0, 4.0]])
    candidate = np.array([[2.0, 3.0], [3.0, 2.0]])
    assert overlap(baseline, candidate) is None
    r = compare_fronts(baseline, candidate)
    assert r["overlap"] is None and r["levels"] == [] and r["largest"] is None
    assert improvement_curve(baseline, candidate)[0].size == 0
    r.update(level_objective="weighted_capping_percent", objective="packaging_seatback_top_cm")
    text = coverage_text(r, "passive", "semiactive")
    assert "do not overlap in neck measure" in text and "no comparison" in text
    assert "0-1 % of capping" in text and "2-3 % of capping" in text
    other = dict(compare_fronts(baseline, candidate, along=1), level_objective="packaging_seatback_top_cm",
                 objective="weighted_capping_percent")
    rows = comparison_rows({"at_equal_first": r, "at_equal_second": other, "interpolation": "staircase"})
    assert [row[1] for row in rows] == ["no overlap", "no overlap"]
    # a partial overlap names what lies outside it
    r = dict(compare_fronts(np.array([[0.0, 5.0], [3.0, 4.0]]), np.array([[2.0, 3.0], [5.0, 2.0]])),
             level_objective="weighted_capping_percent", objective="packaging_seatback_top_cm")
    text = coverage_text(r, "passive", "semiactive")
    assert "neck measure 2-3 % of capping" in text
    assert "only the passive front below 2" in text and "only the semiactive front above 3" in text


def test_hypervolume_hand_computed_with_the_fixed_reference():
    # (5, .5) lies beyond the reference, (2.5, 2.5) is dominated
    pts = np.array([[1.0, 3.0], [2.0, 2.0], [3.0, 1.0], [5.0, 0.5], [2.5, 2.5]])
    assert hypervolume_2d(pts, [4.0, 4.0]) == pytest.approx(3 * 1 + 2 * 1 + 1 * 1)
    ref, why = default_reference(["weighted_capping_percent", "packaging_seatback_top_cm"])
    assert ref == [100.0, 50.0] and "capping limit" in why[0] and "cm" in why[1]
    # (40, 30) and (60, 20) against (100, 50): 60 * 20 + 40 * 10
    assert hypervolume_2d(np.array([[40.0, 30.0], [60.0, 20.0]]), ref) == pytest.approx(1600.0)
    with pytest.raises(KeyError):
        default_reference(["weighted_capping_percent", "something_else"])


def test_hypervolume_history_is_monotone_and_ends_at_the_whole_set():
    rng = np.random.default_rng(3)
    n = 53
    values = rng.uniform(0, 10, size=(n, 2))
    feasible = rng.random(n) < 0.6
    numbers = np.arange(n)
    order = rng.permutation(n)  # the order trials are listed in does not matter
    hist = hypervolume_history(numbers[order], values[order], feasible[order], [10.0, 10.0], 7)
    assert [h["generation"] for h in hist] == list(range(1, 9)) and hist[-1]["trials"] == n
    hv = [h["hypervolume"] for h in hist]
    assert all(b >= a for a, b in zip(hv, hv[1:]))
    assert hv[-1] == pytest.approx(hypervolume_2d(values[feasible], [10.0, 10.0]))
    assert hist[0]["feasible"] == int(feasible[:7].sum())


def test_convergence_rule():
    assert converged([1.0, 2.0, 3.0]) == (False, None, None)  # too few generations
    ok, change, since = converged([1.0, 2.0, 3.0, 3.0, 3.001, 3.002, 3.003])
    assert ok and change == pytest.approx(0.003 / 3.003) and since == 6
    ok, change, since = converged([1.0, 2.0, 3.0, 3.0, 3.0, 3.5])
    assert not ok and change == pytest.approx(0.5 / 3.5) and since is None


def test_paper_design_infeasible_is_hollow_and_labelled():
    from seattune.optimize.front_plots import plot_fronts
    from seattune.optimize.report import infeasible_label
    from seattune.optimize.study import Constraints

    definition = SimpleNamespace(constraints=Constraints())
    assert infeasible_label(definition, (0.0603, -12.8, -0.5)) == "infeasible: stroke 12.06 cm > 12"
    assert infeasible_label(definition, (-5.0, -12.8, -0.5)) is None
    assert (infeasible_label(definition, (-5.0, 1.5, 1.5))
            == "infeasible: seatback rotation 33.5 deg > 32, 2 capped pulses")
    fronts = {"pp": (SimpleNamespace(seat="passive"), [(None, (40.0, 30.0)), (None, (35.0, 32.0))]),
              "ps": (SimpleNamespace(seat="semiactive"), [(None, (38.0, 29.0))])}
    points = {"paper passive seat": (39.1, 32.3), "paper semiactive seat": (36.3, 36.7)}
    status = {"paper passive seat": None, "paper semiactive seat": "infeasible: stroke 12.06 cm > 12"}
    fig = plot_fronts(fronts, points, ["weighted_capping_percent", "packaging_seatback_top_cm"],
                      ["minimize", "minimize"], status)
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    semi = next(ln for k, ln in lines.items() if k.startswith("paper semiactive seat"))
    passive = next(ln for k, ln in lines.items() if k.startswith("paper passive seat"))
    assert "infeasible: stroke 12.06 cm > 12" in semi.get_label() and "reference only" in semi.get_label()
    assert semi.get_markerfacecolor() == "none" and passive.get_markerfacecolor() != "none"
    assert "infeasible" not in passive.get_label()


# --- the front of a study's trials: Optuna's best_trials, feasible only --------------------------

def _constructed_study(with_constraints: bool):
    """An in-memory study (minimise, maximise) of 60 random trials, every fifth infeasible and
    several of those dominating feasible ones, with exact duplicates of feasible front points."""
    import optuna

    rng = np.random.default_rng(11)
    study = optuna.create_study(directions=["minimize", "maximize"])
    values = [list(v) for v in rng.random((60, 2)).round(2)]
    first = min((v for i, v in enumerate(values) if i % 5), key=lambda v: (v[0], -v[1]))  # on the front
    values += [first, first]  # exact duplicates of a front point: the first of them is kept
    values += [[-1.0, 2.0]]  # an infeasible trial dominating every other (made infeasible below)
    trials = []
    for i, v in enumerate(values):
        feasible = i % 5 != 0 and i != len(values) - 1
        attrs = {"constraints": [-1.0 if feasible else 1.0]} if with_constraints else {}
        trials.append(optuna.trial.create_trial(values=v, user_attrs={"feasible": feasible}, system_attrs=attrs))
    study.add_trials(trials)
    return study


def _hand_written_front(study) -> list[int]:
    """The selection export and status made before: non_dominated over the feasible trials."""
    from seattune.optimize._store import feasible_complete
    from seattune.optimize.pareto import non_dominated, to_minimisation

    feas = feasible_complete(study)
    mask = non_dominated(to_minimisation(np.array([t.values for t in feas]),
                                         [d.name.lower() for d in study.directions]))
    return [t.number for t, m in zip(feas, mask) if m]


@pytest.mark.parametrize("with_constraints", [True, False])
def test_feasible_front_is_optunas_best_trials_filtered_to_feasible(with_constraints):
    """Same set as the hand-written filter, with the constraints recorded (best_trials honours them)
    and without (best_trials then holds the infeasible dominating trial: the feasible trials'
    own front is taken instead, not best_trials minus the infeasible ones)."""
    from seattune.optimize.pareto import feasible_front

    study = _constructed_study(with_constraints)
    expected = _hand_written_front(study)
    assert len(expected) >= 3
    assert [t.number for t in feasible_front(study)] == expected
    naive = [t.number for t in study.best_trials if t.user_attrs["feasible"]]
    if not with_constraints:
        assert naive != expected  # what filtering best_trials afterwards would have given


# --- the front figure's comparison labels: clear of each other and of the fronts ------------------

def _committed_fronts_figure(folder):
    """fronts.png of a committed `seattune pareto` result, redrawn from its summary.json and CSVs."""
    import csv
    import json
    from pathlib import Path

    from seattune.optimize.front_plots import plot_fronts

    d = Path(__file__).resolve().parents[1] / "results" / "pareto" / folder
    summary = json.loads((d / "summary.json").read_text())
    names = summary["objectives"]
    fronts = {}
    for name, st in summary["studies"].items():
        with open(d / f"{name}_front.csv") as fh:
            rows = list(csv.DictReader(fh))
        fronts[name] = (SimpleNamespace(seat=st["seat"]),
                        [(None, (float(r[names[0]]), float(r[names[1]]))) for r in rows])
    status = {k: v["label"] for k, v in summary["paper_designs_feasibility"].items()}
    return plot_fronts(fronts, {k: tuple(v) for k, v in summary["paper_designs"].items()}, names,
                       summary["directions"], status, summary["comparison"]), fronts


@pytest.mark.parametrize("folder", ["", "with_recliner"])
def test_front_comparison_labels_overlap_neither_each_other_nor_the_fronts(folder):
    from matplotlib.text import Text

    fig, fronts = _committed_fronts_figure(folder)
    fig.savefig(__import__("io").BytesIO(), format="png", dpi=120)  # as `seattune pareto` writes it
    fig.draw_without_rendering()
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    notes = [t for t in ax.texts if t.get_gid() == "comparison label"]
    assert len(notes) == 10  # five levels each way
    boxes = []
    for t in notes:
        t.update_positions(renderer)
        boxes.append(Text.get_window_extent(t, renderer))
    for i in range(len(boxes)):
        for j in range(i):
            assert not boxes[i].overlaps(boxes[j]), (notes[i].get_text(), notes[j].get_text())
    frame = ax.get_window_extent(renderer)
    vertices = ax.transData.transform(np.array([v for _, front in fronts.values() for _, v in front]))
    for t, b in zip(notes, boxes):
        assert frame.x0 <= b.x0 and b.x1 <= frame.x1 and frame.y0 <= b.y0 and b.y1 <= frame.y1, t.get_text()
        inside = (vertices[:, 0] >= b.x0) & (vertices[:, 0] <= b.x1) & (vertices[:, 1] >= b.y0) & (vertices[:, 1] <= b.y1)
        assert not inside.any(), t.get_text()


def test_pareto_seeds_rule_history_and_verdict_on_constructed_numbers():
    """The over-seeds benchmark: the rule's first generation and whether it broke afterwards,
    and its verdict rule (higher on every seed and by more than the two spreads together)."""
    from seattune.benchmarks.pareto_seeds import rule_history, summarise

    flat_then_jump = [100.0, 110.0, 110.1, 110.2, 110.2, 120.0, 120.1, 120.1, 120.1]
    assert rule_history(flat_then_jump) == {"rule_first_met_generation": 5, "rule_broken_after_first_met": True}
    assert rule_history([100.0, 110.0, 120.0, 130.0]) == {"rule_first_met_generation": None,
                                                          "rule_broken_after_first_met": None}

    def rows(passive, semiactive):
        return [{"seed": k, "study": n, "seat": seat, "hypervolume": hv, "converged": True}
                for k, (a, b) in enumerate(zip(passive, semiactive)) for n, seat, hv in (("p", "passive", a), ("s", "semiactive", b))]

    def verdict(passive, semiactive):
        diff = [{"hypervolume_difference": b - a, "median_saving_at_equal_neck_cm": None,
                 "median_gain_at_equal_packaging_capping_percent": None} for a, b in zip(passive, semiactive)]
        return summarise(rows(passive, semiactive), diff, 10)["verdict"].split(":")[0]

    assert verdict([100, 101, 99], [110, 111, 109]) == "semiactive better"
    assert verdict([100, 101, 99], [90, 91, 89]) == "passive better"
    assert verdict([100, 110, 90], [104, 112, 95]) == "not separated by the seeds"   # higher, within the spread
    assert verdict([100, 101, 99], [110, 100, 109]) == "not separated by the seeds"  # not on every seed
