"""The benchmark harness behind ``seattune bench``: timings on this machine, as medians.

Each measurement runs once to warm up, then ``repeat`` times; the median is reported (the
start-up ones and the worker comparison are whole processes). Keys:

one_pulse_s            one pulse (SN16, 0-300 ms), exact semiactive model, one process
pulse_set_s            one parameter set over all 23 pulses (criteria and scores included)
objective_s            the smooth objective alone (studies/semiactive_controller.toml: 17 design
                       variables, 23 pulses, eps 0.01, the reverse step jitted)
objective_gradient_s   the smooth objective with its full gradient (reverse mode), same case
gradient_over_objective  objective_gradient_s / objective_s
gradient_build_s       building that objective and its gradient (the AD graph over the pulses, the
                       jitted step and its reverse compiled with gcc); gradient_first_call_s: the
                       first gradient evaluation after it (CasADi's lazy set-up)
solve_ivp_over_ours    scipy solve_ivp (LSODA) on the same right-hand side at the tolerance that
                       reproduces our criteria within 1 %, over our time, on SN16 with the
                       passive seat (REFERENCE_SEAT; our time there: reference_one_pulse_s)
cvodes_over_ours       the same through CasADi's cvodes
two_workers_speedup    trials per minute of the quickstart study, 2 workers over 1
cold_start_s / warm_start_s  process start to the first finished simulation, without / with the
                       compiled-artefact cache

``quick=True`` (``seattune bench --quick``, the form the tests run, about 30 s): every path above
but the references and the cold start, on a small case, so that nothing in it can break
silently: one_pulse_s and warm_start_s as above (warm: the user's cache); pulse_set_s over
QUICK_PULSES; the smooth objective and gradient of the quickstart study (4 design variables) on
one pulse over a QUICK_RECORD_S record, not jitted (the jitted build takes 70-200 s);
the worker comparison on the quickstart study over QUICK_PULSES for QUICK_TRIALS trials. Its
timings are not comparable with the targets (the table says so). The cvodes and solve_ivp
references and the cold start (a gcc compile) are left out.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TARGETS = {"one_pulse_s": ("<=", 0.020), "pulse_set_s": ("<=", 0.40), "gradient_over_objective": ("<=", 3.0),
           "solve_ivp_over_ours": (">=", 20.0), "cvodes_over_ours": (">=", 2.0),
           "two_workers_speedup": (">=", 1.7), "warm_start_s": ("<=", 2.0), "cold_start_s": ("", None)}


REFERENCE_SEAT = "passive"
"""The seat the references are timed on. On the semiactive seat no tolerance reproduces our
criteria within 1 %: the sampled controller's release, one 0.1 ms period earlier or later, moves
them by up to 1.4 % (docs/model.md, "The effective mass held at release"), and cvodes converges
to criteria 1.0-1.2 % from ours at every rtol from 1e-3 to 1e-7 (SN16, NIC and Fsh+). On the
passive seat it reproduces them within 0.05 % from rtol 1e-5."""


def _median_time(fn, repeat: int) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def machine() -> dict:
    info = {"platform": platform.platform(), "python": sys.version.split()[0], "cpus": os.cpu_count(),
            "processor": platform.processor() or platform.machine()}
    try:
        import casadi

        info["casadi"] = casadi.__version__
    except ImportError:
        pass
    try:
        with open("/proc/meminfo") as fh:
            info["memory_kb"] = int(fh.readline().split()[1])
    except OSError:
        pass
    return info


def _criteria_close(a: dict, b: dict, tol: float = 0.01) -> bool:
    keys = ("NIC", "Nkm", "vr", "Fsh_pos", "Fsh_neg", "Ftn", "MyU", "FshL", "MyL", "T1a", "HrCt")
    return all(abs(a[k] - b[k]) <= tol * max(abs(b[k]), 1e-9) for k in keys)


def solve_ivp_timeseries(sim, pulse, rtol: float, method: str = "LSODA"):
    """The model through scipy's solve_ivp (restarted at each control instant)."""
    import casadi as ca
    from scipy.integrate import solve_ivp

    from seattune.simulation.reference import integrate_by_control_period
    from seattune.simulation.simulator import timeseries_from_states

    model, opts = sim.model, sim.options
    p = np.asarray(sim.parameters(None).vector())
    x = ca.SX.sym("x", model.n_states)
    t = ca.SX.sym("t")
    a = ca.SX.sym("a")
    xdot, _ = model.rhs(x, p, t, a)
    f = ca.Function("f", [t, x, a], [xdot])
    jac = ca.Function("J", [t, x, a], [ca.jacobian(xdot, x)])
    h, dtc = opts.step_s, opts.control_period_s
    per = int(round(dtc / h))

    def period(state, tk):
        sol = solve_ivp(lambda tt, xx: np.asarray(f(tt, xx, pulse.acceleration(tt))).ravel(), (tk, tk + dtc), state,
                        method=method, t_eval=tk + np.arange(1, per + 1) * h, rtol=rtol, atol=rtol * 1e-2,
                        jac=(lambda tt, xx: np.asarray(jac(tt, xx, pulse.acceleration(tt)))) if method != "RK45" else None)
        return sol.y

    X = integrate_by_control_period(model, p, pulse, opts, h, period)
    return timeseries_from_states(model, p, X, pulse, h, f"solve_ivp ({method}), pulse {pulse.name}")


def _first_simulation_seconds(cache_dir: str) -> float:
    code = ("import time; t0=time.perf_counter();"
            "from seattune.pulses.library import get_pulse;"
            "from seattune.simulation.simulator import Simulator;"
            "Simulator.for_seat('semiactive').run(get_pulse('SN16'));"
            "print(time.perf_counter()-t0)")
    env = {**os.environ, "SEATTUNE_CACHE": cache_dir}
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, env=env, capture_output=True, text=True)
    return time.perf_counter() - t  # includes the interpreter start


QUICK_PULSES = "SN16,TR24"
QUICK_RECORD_S = 0.1
QUICK_TRIALS = 6
STUDIES = Path(__file__).resolve().parents[1] / "studies"


def _trials_per_minute(n_jobs: int, n_trials: int, workdir: Path, pulses: str | None = None) -> tuple[float, float]:
    """(steady, wall) trials per minute of the quickstart study with ``n_jobs`` workers
    (``pulses``: another pulse set for it, as its ``[pulses] set``).

    steady: finished trials over the span from the first trial's start to the last one's end,
    from the study's own records (sampling, evaluation and storage included; the workers'
    process start and model loading excluded: that is ``warm_start_s``). wall: over the whole
    command, start-up included.
    """
    from seattune.optimize._runner import run_study
    from seattune.optimize.study import load_study

    study_file = STUDIES / "quickstart.toml"
    if pulses is not None:  # a copy of the file: the worker processes load the study from its text
        text = study_file.read_text(encoding="utf-8")
        assert 'set = "all"' in text, study_file
        study_file = workdir / f"quickstart-{n_jobs}.toml"
        study_file.write_text(text.replace('set = "all"', f'set = "{pulses}"'), encoding="utf-8")
    study = load_study(study_file)
    storage = str(workdir / f"bench-{n_jobs}.log")
    t = time.perf_counter()
    ostudy = run_study(study, storage_url=storage, n_trials=n_trials, n_jobs=n_jobs, progress=False)
    wall = n_trials / ((time.perf_counter() - t) / 60.0)
    done = [tr for tr in ostudy.get_trials(deepcopy=False) if tr.datetime_complete is not None]
    span = (max(tr.datetime_complete for tr in done) - min(tr.datetime_start for tr in done)).total_seconds()
    return len(done) / (span / 60.0), wall


def gradient_timing(quick: bool = False, repeat: int = 2, log=print) -> dict:
    """The smooth objective's build, value and gradient timings (module docstring): the shipped
    semiactive controller study (17 variables, 23 pulses, jitted), or with ``quick`` the
    quickstart study's 4 variables on one pulse over a short record, not jitted."""
    import dataclasses
    import warnings

    from seattune.optimize._runner import paper_design
    from seattune.optimize.problem import TuningProblem
    from seattune.optimize.smooth_objective import build_smooth_objective
    from seattune.optimize.study import load_study
    from seattune.simulation.simulator import SimulationOptions

    study = load_study(STUDIES / ("quickstart.toml" if quick else "semiactive_controller.toml"))
    options = None
    if quick:
        study = dataclasses.replace(study, pulse_set=QUICK_PULSES.split(",")[0])
        options = SimulationOptions(duration_s=QUICK_RECORD_S)
    problem = TuningProblem(study)
    design = paper_design(study)
    x0 = np.array([v.to_internal(design[v.name]) for v in study.variables])
    with warnings.catch_warnings():
        if quick:  # the short record ends before the head's rebound peak; the timing does not care
            warnings.filterwarnings("ignore", message=".*no rebound peak.*")
        t = time.perf_counter()
        obj = build_smooth_objective(problem, x0, 0.01, options=options, jit=not quick)
        obj.gradient_fn  # the reverse graph, built on first use
        out = {"gradient_build_s": time.perf_counter() - t}
        t = time.perf_counter()
        obj.gradient(x0)
        out["gradient_first_call_s"] = time.perf_counter() - t
        out["objective_s"] = _median_time(lambda: obj.value(x0), repeat)
        out["objective_gradient_s"] = _median_time(lambda: obj.gradient(x0), repeat)
    out["gradient_over_objective"] = out["objective_gradient_s"] / out["objective_s"]
    out["gradient_case"] = (f"{study.path.name}: {len(study.variables)} variables, {len(problem.pulses)} pulse(s), "
                            f"{(options or SimulationOptions()).duration_s:g} s record, "
                            f"{'not jitted' if quick else 'jitted'}")
    log(f"gradient ({out['gradient_case']}): build {out['gradient_build_s']:.1f} s, first call "
        f"{out['gradient_first_call_s']:.2f} s; objective {out['objective_s']:.3f} s, with gradient "
        f"{out['objective_gradient_s']:.3f} s")
    return out


def run_benchmarks(repeat: int = 5, log=print, workers_trials: int = 40, quick: bool = False) -> dict:
    """Every measurement of the module docstring (``quick``: its short form)."""
    from seattune.criteria.whiplash import compute_criteria
    from seattune.pulses.io import resolve_pulses
    from seattune.pulses.library import get_pulse, library_pulses
    from seattune.simulation.batch import evaluate_pulses, simulator
    from seattune.simulation.reference import reference_timeseries

    if quick:
        repeat, workers_trials = min(repeat, 2), min(workers_trials, QUICK_TRIALS)
    out: dict = {"machine": machine(), "repeat": repeat, "quick": quick}
    pulse = get_pulse("SN16")
    sim = simulator("semiactive")
    out["one_pulse_s"] = _median_time(lambda: sim.run(pulse), repeat)
    log(f"one_pulse_s {out['one_pulse_s']:.4f}")
    pulses = resolve_pulses(QUICK_PULSES) if quick else library_pulses()
    out["pulse_set_n_pulses"] = len(pulses)
    out["pulse_set_s"] = _median_time(lambda: evaluate_pulses("semiactive", {}, pulses), repeat)
    log(f"pulse_set_s {out['pulse_set_s']:.3f} ({len(pulses)} pulses)")
    out.update(gradient_timing(quick=quick, repeat=max(1, repeat // 2), log=log))
    if not quick:  # the references on the passive seat (REFERENCE_SEAT)
        ref_sim = simulator(REFERENCE_SEAT)
        out["reference_one_pulse_s"] = _median_time(lambda: ref_sim.run(pulse), repeat)
        ours = compute_criteria(ref_sim.run(pulse).timeseries).as_dict()
    for key, runner, tols in (() if quick else (
            ("cvodes_over_ours", lambda r: reference_timeseries(ref_sim, pulse, rtol=r, atol=r * 1e-2),
             (1e-3, 1e-4, 1e-5, 1e-6)),
            ("solve_ivp_over_ours", lambda r: solve_ivp_timeseries(ref_sim, pulse, r), (1e-3, 1e-4, 1e-5)))):
        for rtol in tols:
            t = time.perf_counter()
            ts = runner(rtol)
            elapsed = time.perf_counter() - t
            if _criteria_close(compute_criteria(ts).as_dict(), ours):
                out[key] = elapsed / out["reference_one_pulse_s"]
                out[key.replace("_over_ours", "_rtol")] = rtol
                break
        else:
            out[key] = None
        log(f"{key} {out[key]}")
    with tempfile.TemporaryDirectory() as tmp:
        sub = QUICK_PULSES if quick else None
        tpm1, wall1 = _trials_per_minute(1, workers_trials, Path(tmp), sub)
        tpm2, wall2 = _trials_per_minute(2, workers_trials, Path(tmp), sub)
    out["trials_per_minute_1_worker"] = tpm1
    out["trials_per_minute_2_workers"] = tpm2
    out["two_workers_speedup"] = tpm2 / tpm1
    out["two_workers_speedup_wall"] = wall2 / wall1
    log(f"trials/min 1 worker {tpm1:.2f}, 2 workers {tpm2:.2f} (wall, start-up included: {wall1:.2f}, {wall2:.2f})")
    if not quick:
        cold = []
        for _ in range(max(1, repeat // 2)):
            with tempfile.TemporaryDirectory() as tmp:
                cold.append(_first_simulation_seconds(tmp))
        out["cold_start_s"] = statistics.median(cold)
        with tempfile.TemporaryDirectory() as tmp:
            _first_simulation_seconds(tmp)  # fills this cache
            out["warm_start_s"] = statistics.median(_first_simulation_seconds(tmp) for _ in range(repeat))
    else:  # the cache this process's simulations have just filled (no compile)
        from seattune.simulation._cache import cache_dir

        out["warm_start_s"] = statistics.median(_first_simulation_seconds(str(cache_dir())) for _ in range(repeat))
    log(f"cold_start_s {out.get('cold_start_s', float('nan')):.2f} warm_start_s {out['warm_start_s']:.2f}")
    return out


def table(results: dict) -> str:
    """The measurements against their targets (a quick run's are not comparable: "-")."""
    rows = ["| key | value | target | met |", "|---|---|---|---|"]
    keys = list(TARGETS) + [k for k in ("objective_gradient_s", "gradient_build_s") if k in results]
    for key in keys:
        op, target = TARGETS.get(key, ("", None))
        v = results.get(key)
        met = ("-" if v is None or target is None or results.get("quick")
               else ("yes" if (v <= target if op == "<=" else v >= target) else "no"))
        rows.append(f"| {key} | {'n/a' if v is None else f'{v:.4g}'} | {op} {target if target is not None else ''} | {met} |")
    return "\n".join(rows)


def save(results: dict, path: Path) -> None:
    from seattune import _io

    _io.write_text(path, json.dumps(results, indent=2) + "\n")
