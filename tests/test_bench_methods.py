"""The methods benchmark's table (benchmarks/methods.py): best feasible value at given times per
run, and min / median / max over a method's seeds, from constructed runs."""

from seattune.benchmarks.methods import best_at, table


def _run(method, seed, points):
    best, trials = None, []
    for t, v, feasible in points:
        if feasible and (best is None or v > best):
            best = v
        trials.append({"t_s": t, "value": v, "feasible": feasible, "best_feasible": best})
    return {"method": method, "seed": seed, "n_trials": len(points), "trials": trials}


def test_best_at_counts_only_trials_completed_by_then():
    r = _run("tpe", 1, [(10.0, 2.9, False), (50.0, 3.0, True), (170.0, 3.1, True), (500.0, 3.2, True)])
    assert best_at(r, 30.0) is None          # only an infeasible trial yet
    assert best_at(r, 60.0) == 3.0
    assert best_at(r, 180.0) == 3.1
    assert best_at(r, 600.0) == 3.2


def test_table_has_each_run_and_the_spread_over_seeds():
    runs = [_run("tpe", s, [(30.0, 3.0 + s / 100, True), (400.0, 3.1 + s / 100, True)]) for s in (1, 2, 3)]
    runs.append(_run("gradient", 1, [(100.0, 3.05, True)]))
    header, rows = table(runs)
    assert header == ["method", "seed", "n_trials", "best_at_1_min", "best_at_3_min", "best_at_10_min"]
    assert rows[0] == ["tpe", 1, 2, 3.01, 3.01, 3.11]
    spread = {r[1]: r[3:] for r in rows if r[0] == "tpe" and r[1] in ("min", "median", "max")}
    assert spread["min"] == [3.01, 3.01, 3.11] and spread["max"] == [3.03, 3.03, 3.13]
    assert spread["median"][2] == 3.12
    assert ["gradient", 1, 1, None, 3.05, 3.05] in rows  # one seed: no spread rows
    assert not [r for r in rows if r[0] == "gradient" and r[1] == "min"]
