"""Each criterion and scoring rule is defined once (seattune.criteria.definitions,
seattune.scoring.rules) over an array backend: exact (numpy) for the criteria and the score,
smooth (CasADi) for the gradient path. The smooth side tends to the exact one as eps -> 0, and
a criterion a limit set names that the smooth side lacks raises instead of being skipped."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from seattune.criteria.backend import EXACT, Smooth
from seattune.criteria.definitions import DEFINITIONS
from seattune.criteria.whiplash import CRITERIA_KEYS, compute_criteria
from seattune.errors import InputError
from seattune.scoring import rules
from seattune.scoring.euroncap import CriterionLimits, LimitSet, load_protocol, score

# under pytest-xdist on one worker with the other tests of the smooth model (group "smooth"):
# its compiled steps and CFC filter functions are built once in that process (lru caches)
pytestmark = pytest.mark.xdist_group("smooth")


@pytest.fixture(scope="module")
def run(sn16):
    from seattune.optimize.smooth_objective import _smooth_criteria
    from seattune.simulation.simulator import Simulator

    ts = Simulator.for_seat("passive").run(sn16).timeseries
    ch = {k: ca.DM(np.asarray(ts[k])[None, :]) for k in ts}
    exact = compute_criteria(ts).as_dict()
    smooth = {k: (v if v is None or isinstance(v, float) else float(v))
              for k, v in _smooth_criteria(ch, ts, ts.dt, 1e-5).items()}
    return exact, smooth


def test_one_definition_per_criterion_in_the_documented_order():
    assert tuple(DEFINITIONS) == CRITERIA_KEYS


def test_smooth_criteria_tend_to_the_exact_ones(run):
    exact, smooth = run
    assert set(smooth) == set(exact)
    for name, value in exact.items():
        tol = 10 * 1e-5 * DEFINITIONS[name].scale * np.log(5000) + 1e-9 * abs(value)
        assert smooth[name] == pytest.approx(value, abs=tol), name


@pytest.mark.parametrize("protocol", ["kaya2024", "euroncap2026"])
def test_smooth_score_and_margins_tend_to_the_exact_ones(run, protocol):
    exact, smooth_crit = run
    b = Smooth(1e-6)
    crit = {k: ca.DM(v) if k != "HrCt" else v for k, v in smooth_crit.items()}
    for lim in load_protocol(protocol).limit_sets.values():
        points, not_capped = rules.total(b, rules.criterion_points(b, crit, lim), rules.caps(b, crit, lim),
                                         rules.deduction(b, crit, lim))
        s = score(exact, lim)
        assert float(points) == pytest.approx(s.points, abs=1e-3)
        assert float(not_capped) == pytest.approx(0.0 if s.capped else 1.0, abs=1e-6)
        for fn in (rules.hpl_margin, rules.capping_margin):
            assert float(fn(b, crit, lim)) == pytest.approx(fn(EXACT, exact, lim), abs=1e-3), fn.__name__
        pct = rules.percent_of_capping(b, crit, lim)
        assert set(pct) == set(rules.percent_of_capping(EXACT, exact, lim))  # joint caps included


def test_a_criterion_the_smooth_side_lacks_raises_and_is_not_skipped(run):
    from seattune.optimize.smooth_objective import _smooth_margin, _smooth_score

    exact, smooth = run
    lim = load_protocol("kaya2024").limit_sets["medium"]
    extra = LimitSet("x", "p", "", "", {**lim.criteria, "head_rot_deg": CriterionLimits("head_rot_deg", "deg", cl=30.0)})
    with pytest.raises(InputError, match=r"criteria\['head_rot_deg'\].*no definition"):
        _smooth_score(smooth, extra, 0.1)
    with pytest.raises(InputError, match=r"criteria\['head_rot_deg'\]"):
        score(exact, extra)  # the exact score says the same
    without = {k: v for k, v in smooth.items() if k != "Nkm"}  # capped only, no points: once skipped
    with pytest.raises(InputError, match=r"criteria\['Nkm'\].*no definition"):
        _smooth_score(without, lim, 0.1)
    with pytest.raises(InputError, match=r"criteria\['Nkm'\]"):
        _smooth_margin(without, lim, 0.1, "capping")
    absent = {**smooth, "NDI_pos": None}  # a channel the source lacks
    ndi = LimitSet("n", "p", "", "", {"NDI_pos": CriterionLimits("NDI_pos", "deg", cl=20.0)})
    with pytest.raises(InputError, match=r"criteria\['NDI_pos'\]"):
        _smooth_score(absent, ndi, 0.1)


def test_each_backend_operation_tends_to_the_exact_one():
    x = np.array([0.3, -1.2, 2.5, 2.4, -0.1])
    s = Smooth(1e-7)
    row = ca.DM(x[None, :])
    f = lambda v: np.asarray(ca.DM(v)).ravel() if not isinstance(v, float) else np.array([v])
    pairs = [
        (EXACT.max(x, 1.0), s.max(row, 1.0)),
        (EXACT.min_of([1.0, -2.0], 1.0), s.min_of([ca.DM(1.0), ca.DM(-2.0)], 1.0)),
        (EXACT.abs(x, 1.0), s.abs(row, 1.0)),
        (EXACT.maximum(x, -x, 1.0), s.maximum(row, -row, 1.0)),
        (EXACT.cumtrapz(x, 0.1), s.cumtrapz(row, 0.1)),
        (EXACT.pos(-0.5, 1.0), s.pos(ca.DM(-0.5), 1.0)),
        (EXACT.clip01(1.7, 1.0), s.clip01(ca.DM(1.7), 1.0)),
        (float(EXACT.above(2.0, 1.0, 1.0)), s.above(ca.DM(2.0), 1.0, 1.0)),
        (EXACT.ceiling(1500.0, 1e3), s.ceiling(ca.DM(1500.0), 1e3)),
    ]
    for exact, smooth in pairs:
        np.testing.assert_allclose(f(smooth), np.ravel(exact), atol=1e-5)
    assert s.above(93.0, 92.0, 1.0) == 1.0 and s.above(91.0, 92.0, 1.0) == 0.0  # a held value: exact
