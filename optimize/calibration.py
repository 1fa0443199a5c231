"""Calibration of the passive seat and occupant to the paper's passive-seat results.

The residuals are, per pulse and criterion, ``w_c * log((model + d_c) / (paper + d_c))`` (a
relative error that treats over- and under-prediction alike; ``d_c`` is 5 % of the paper's
median for that criterion, so a near-zero value cannot dominate), plus the group means and
maxima of the seat-pan and seatback top-edge displacements of Tables A3-A5. They are minimised
with scipy's trust-region-reflective least squares in the design variables' internal
coordinates (log10 for log-scale ones), from the model's current defaults, within bounds.

Only passive-seat results are targets. Progress is written after every evaluation
(``progress.json``, atomic), so an interrupted calibration keeps its best point.
"""

from __future__ import annotations

import csv
import datetime as _dt
import io
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from seattune import __version__, _input, _io
from seattune.errors import InputError
from seattune.optimize.space import DesignVariable, parse_design_variables
from seattune.pulses.io import resolve_pulses
from seattune.simulation.batch import criteria_matrix, evaluate_pulses

log = logging.getLogger(__name__)

TARGET_CRITERIA = ("NIC", "Nkm", "Fsh_neg", "Ftn", "MyU", "FshL", "MyL", "T1a", "HrCt", "vr")
"""The criteria whose median relative error the model issue asks to keep within 20 %."""


@dataclass(frozen=True)
class CalibrationStudy:
    """A calibration study file (``studies/calibration.toml``), read and checked: the passive seat's
    parameters to fit, the targets and weights, the method and its budget."""

    path: Path
    name: str
    seat: str
    max_evaluations: int
    method: str
    global_evaluations: int
    seed: int
    n_jobs: int
    pulses: str
    weights: Mapping[str, float]
    displacement_weight: float
    table_a2: Path
    tables_a3_a5: Path
    variables: tuple[DesignVariable, ...]
    release_pulse: str = "SN16"
    release_target_ms: float | None = None
    release_weight: float = 0.0
    fit_pulses: tuple[int, ...] | None = None
    """Pulse numbers of the cross-validation fit (the others are held out); None: no split."""


def load_calibration_study(path: str | Path) -> CalibrationStudy:
    """The calibration study at ``path``, every key checked (an InputError names the file and key); the
    targets are the paper's passive results (Tables A2-A5)."""
    from seattune.model.system import model_parameters

    path = Path(path)
    data = _input.load_toml(path, "calibration study file")  # bounded, UTF-8, nesting checked
    study, targets = _table(data, "study", f"{path}: study"), _table(data, "targets", f"{path}: targets")
    seat = study.get("seat", "passive")
    if seat != "passive":
        raise InputError(f"{path}: study.seat", f"{seat!r}: calibration targets are the passive seat's")
    method = study.get("method", "least_squares")
    if method not in ("least_squares", "tpe+least_squares"):
        raise InputError(f"{path}: study.method", f"{method!r}: expected 'least_squares' or 'tpe+least_squares'")
    declared = {p.name: p for p in model_parameters(seat)}
    variables = parse_design_variables(data.get("parameters", []), str(path), declared)
    weights = targets.get("weights", {c: 1.0 for c in TARGET_CRITERIA})
    if not isinstance(weights, dict):
        raise InputError(f"{path}: targets.weights", f"{weights!r}: expected a table criterion = weight")
    for k, v in weights.items():
        _finite(v, f"{path}: targets.weights.{k}", "a finite number >= 0 (the criterion's weight)")
    base = path.parent
    release = _table(targets, "release", f"{path}: targets.release")
    for key in ("table_a2", "tables_a3_a5"):
        if not isinstance(targets.get(key, ""), str):
            raise InputError(f"{path}: targets.{key}", f"{targets[key]!r}: expected a file path (relative to the study)")
    cv = data.get("cross_validation", {})
    fit = cv.get("fit_pulses")
    if fit is not None and (not isinstance(fit, list) or not all(isinstance(k, int) and 1 <= k <= 23 for k in fit)):
        raise InputError(f"{path}: cross_validation.fit_pulses", f"{fit!r}: expected a list of pulse numbers 1-23")
    target_ms = release.get("target_ms")
    if target_ms is not None:  # its log is a residual: 0 or less has none
        _finite(target_ms, f"{path}: targets.release.target_ms",
                "a release time in ms > 0 (the seat-pan's release after T0, e.g. 50.0)", positive=True)
    out = CalibrationStudy(
        path=path, name=study.get("name", path.stem), seat=seat,
        max_evaluations=_count(study, "max_evaluations", 200, f"{path}: study", 1), method=method,
        global_evaluations=_count(study, "global_evaluations", 0, f"{path}: study"),
        seed=_count(study, "seed", 0, f"{path}: study"),
        n_jobs=_count(study, "n_jobs", 1, f"{path}: study", 1), pulses=str(study.get("pulses", "all")),
        weights=dict(weights),
        displacement_weight=_finite(targets.get("displacement_weight", 1.0), f"{path}: targets.displacement_weight",
                                    "a finite number >= 0"),
        table_a2=base / targets.get("table_a2", "reference/table_a2_passive.csv"),
        tables_a3_a5=base / targets.get("tables_a3_a5", "reference/tables_a3_a5_passive.toml"),
        variables=variables, release_pulse=str(release.get("pulse", "SN16")),
        release_target_ms=None if target_ms is None else float(target_ms),
        release_weight=_finite(release.get("weight", 0.0), f"{path}: targets.release.weight", "a finite number >= 0"),
        fit_pulses=tuple(fit) if fit is not None else None)
    paper = read_table_a2(out.table_a2)  # checked now, not after the results folder is made
    columns = next(iter(paper.values()))
    unknown = [c for c in out.weights if c not in columns]
    if unknown:
        raise InputError(f"{path}: targets.weights.{unknown[0]}", f"{unknown[0]!r} is not a column of "
                                                                 f"{out.table_a2}; expected one of {', '.join(columns)}")
    _input.load_toml(out.tables_a3_a5, "Tables A3-A5 file")
    return out


def _table(data: Mapping, key: str, where: str) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise InputError(where, f"{value!r}: expected a table")
    return value


def _finite(value, where: str, expected: str, positive: bool = False) -> float:
    """``value`` as a float: a finite number >= 0 (> 0 with ``positive``); NaN is refused, which
    ``value < 0`` alone lets through."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value < 0 or (positive and value == 0):
        raise InputError(where, f"{value!r}: expected {expected}")
    return float(value)


def _count(table: Mapping, key: str, default: int, where: str, lowest: int = 0) -> int:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < lowest:
        raise InputError(f"{where}.{key}", f"{value!r}: expected an integer >= {lowest}")
    return value


def read_table_a2(path: Path) -> dict[str, dict[str, float]]:
    """The paper's values per pulse name and criterion (columns pulse, name, then one per
    criterion); every cell a finite number, errors naming the line and column."""
    where = str(path)
    reader = csv.DictReader(io.StringIO(_input.read_text(path, "Table A2 CSV file"), newline=""))
    out: dict[str, dict[str, float]] = {}
    try:
        header = reader.fieldnames or []
        if "name" not in header or len(header) < 3:
            raise InputError(f"{where}:1", f"header {','.join(header)!r}: expected pulse,name and a column per "
                                           "criterion (NIC,Nkm,...)")
        for row in reader:
            at = f"{where}:{reader.line_num}"
            if None in row or None in row.values():
                raise InputError(at, f"{len(row) - (None in row) + len(row.get(None) or [])} fields, expected "
                                     f"{len(header)} (one per header column)")
            values = {}
            for k, v in row.items():
                if k in ("pulse", "name"):
                    continue
                try:
                    x = float(v)
                except ValueError:
                    raise InputError(f"{at}, column {k!r}", f"{v!r} is not a number; expected the paper's {k} "
                                                            f"of pulse {row['name']}") from None
                if not math.isfinite(x):
                    raise InputError(f"{at}, column {k!r}", f"{v!r}: expected a finite number")
                values[k] = x
            if row["name"] in out:
                raise InputError(at, f"pulse {row['name']!r} appears twice; expected one row per pulse")
            out[row["name"]] = values
    except csv.Error as exc:
        raise InputError(f"{where}:{reader.line_num}", f"malformed CSV: {exc}") from None
    if not out:
        raise InputError(where, "no rows: expected one row per pulse")
    return out


class CalibrationProblem:
    """Parameters in, residual vector out (what is evaluated, apart from how it is minimised)."""

    def __init__(self, study: CalibrationStudy, n_jobs: int | None = None,
                 pulse_numbers: tuple[int, ...] | None = None):
        self.study = study
        self.n_jobs = n_jobs or study.n_jobs
        self.pulses = resolve_pulses(study.pulses)
        if pulse_numbers is not None:
            self.pulses = [p for p in self.pulses if p.number in pulse_numbers]
        self.paper = read_table_a2(study.table_a2)
        self.groups = _input.load_toml(study.tables_a3_a5, "Tables A3-A5 file")
        self.criteria = [c for c, w in study.weights.items() if w > 0]
        self.names = [p.name for p in self.pulses]
        missing = [n for n in self.names if n not in self.paper]
        if missing:
            raise InputError(str(study.table_a2), f"no paper values for pulses {missing}")
        P = np.array([[self.paper[n][c] for c in self.criteria] for n in self.names])
        self.P = P
        self.delta = 0.05 * np.median(np.abs(P), axis=0)
        self.w = np.array([study.weights[c] for c in self.criteria])
        self.n_evaluations = 0
        self.best: tuple[float, dict, list] | None = None

    def params(self, x: np.ndarray) -> dict[str, float]:
        return {v.name: v.from_internal(xi) for v, xi in zip(self.study.variables, x)}

    def evaluate(self, params: Mapping[str, float]):
        return evaluate_pulses(self.study.seat, params, self.pulses, n_jobs=self.n_jobs)

    def residuals_of(self, evaluations) -> np.ndarray:
        M = criteria_matrix(evaluations, self.criteria)
        M = np.where(np.isfinite(M), M, 1e3 * (np.abs(self.P) + 1))  # a failed pulse: large error
        r = self.w * np.log((np.abs(M) + self.delta) / (np.abs(self.P) + self.delta))
        return np.concatenate([r.ravel(), self._displacement_residuals(evaluations)])

    def release_residual(self, params: Mapping[str, float]) -> np.ndarray:
        """log(t_release / target) x weight for the study's release pulse (empty if none)."""
        st = self.study
        if st.release_target_ms is None or st.release_weight <= 0:
            return np.zeros(0)
        t = release_time_ms(st.seat, params, st.release_pulse)
        return np.array([st.release_weight * math.log(t / st.release_target_ms)])

    def _displacement_residuals(self, evaluations) -> np.ndarray:
        out = []
        by_number = {ev.number: ev for ev in evaluations}
        for group in ("low_medium", "high"):
            g = self.groups[group]
            lo, hi = g["pulses"]
            evs = [by_number[k] for k in range(lo, hi + 1) if k in by_number and by_number[k].ok]
            if not evs:
                continue
            for key, col in (("sp", "xsp_max_cm"), ("sb", "xsb_max_cm")):
                vals = np.array([ev.criteria[col] for ev in evs])
                for stat, val in (("mean", vals.mean()), ("max", vals.max())):
                    ref = g[key][stat]
                    out.append(self.study.displacement_weight * math.log((val + 0.5) / (ref + 0.5)))
        return np.array(out)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        params = self.params(x)
        evs = self.evaluate(params)
        r = np.concatenate([self.residuals_of(evs), self.release_residual(params)])
        self.n_evaluations += 1
        cost = 0.5 * float(r @ r)
        if self.best is None or cost < self.best[0]:
            self.best = (cost, params, evs)
            log.info("evaluation %d: cost %.4f (best)", self.n_evaluations, cost)
        return r


def release_time_ms(seat: str, params: Mapping[str, float], pulse_name: str) -> float:
    """When the seat-pan is released (ms): the breakaway element half given (its state 0.5);
    the record's end (plus one sample) when it never is, the record's end when the run fails."""
    from seattune.pulses.library import get_pulse
    from seattune.simulation.batch import simulator
    from seattune.simulation.simulator import SimulationError

    sim = simulator(seat)
    try:
        ts = sim.run(get_pulse(pulse_name), params).timeseries
    except SimulationError:  # a failed run is as far from the target as the record allows
        return 1000.0 * sim.options.duration_s
    idx = np.flatnonzero(ts["breakaway_state"] >= 0.5)
    return 1000.0 * (float(ts.time[idx[0]]) if idx.size else float(ts.time[-1]) + ts.dt)


def relative_errors(evaluations, paper: Mapping[str, Mapping[str, float]], criteria) -> dict[str, np.ndarray]:
    """Per criterion, |model/paper - 1| over the pulses."""
    out = {}
    for c in criteria:
        m = np.array([ev.criteria.get(c, np.nan) if ev.ok else np.nan for ev in evaluations])
        p = np.array([paper[ev.pulse][c] for ev in evaluations])
        out[c] = np.abs(m / p - 1)
    return out


class _BudgetSpent(Exception):
    pass


def _global_search(problem: CalibrationProblem, study: CalibrationStudy, x0: np.ndarray, fun, n: int) -> np.ndarray:
    """Optuna TPE over the internal box (seeded, first trial = the current defaults); returns
    the best point found, from which least squares continues."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=study.seed, multivariate=True, n_startup_trials=min(30, n))
    opt = optuna.create_study(sampler=sampler)
    opt.enqueue_trial({v.name: float(x) for v, x in zip(study.variables, x0)})

    def objective(trial):
        x = np.array([trial.suggest_float(v.name, *v.internal_bounds) for v in study.variables])
        try:
            r = fun(x)
        except _BudgetSpent:
            trial.study.stop()
            return float("inf")
        return 0.5 * float(r @ r)

    opt.optimize(objective, n_trials=n)
    best = opt.best_trial.params
    return np.array([best[v.name] for v in study.variables])


def run_calibration(study: CalibrationStudy, *, results_dir: Path, defaults_file: Path | None = None,
                    max_evaluations: int | None = None, n_jobs: int | None = None,
                    cross_validate: bool = False, progress: bool = True) -> dict:
    """Minimise the residuals; write the report and the fitted parameter file
    (``results_dir/calibrated.toml``), and, only if ``defaults_file`` is given, that file too
    (the model's defaults are replaced only on request). With ``cross_validate`` the study's
    ``fit_pulses`` are fitted first (half the budget) and the held-out pulses reported beside
    them (``results_dir/cross_validation/``), then all pulses are fitted. Library warnings go to
    the log (``results_dir/calibration.log``). Returns the summary of the fit on all pulses."""
    import warnings

    results_dir.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(results_dir / "calibration.log", mode="w", encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger("seattune")
    root.addHandler(handler)
    wlog = logging.getLogger("seattune.warnings")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.showwarning = lambda msg, cat, *a, **k: wlog.warning("%s: %s", cat.__name__, msg)
            budget = max_evaluations or study.max_evaluations
            cv = None
            if cross_validate:
                if not study.fit_pulses:
                    raise InputError(f"{study.path}: cross_validation.fit_pulses",
                                     "missing: --cross-validate needs the pulse numbers to fit")
                cv = _fit(study, results_dir / "cross_validation", max(1, budget // 2), n_jobs,
                          study.fit_pulses, progress, "cross-validation fit")
                cv_doc = write_cross_validation_report(study, cv["parameters"], results_dir / "cross_validation", n_jobs)
            summary = _fit(study, results_dir, budget, n_jobs, None, progress, "calibration")
            if cv is not None:
                summary["cross_validation"] = cv_doc
                _io.write_json(results_dir / "summary.json", summary)
            write_defaults_file(results_dir / "calibrated.toml", study, summary["parameters"], summary)
            if defaults_file is not None:
                write_defaults_file(defaults_file, study, summary["parameters"], summary)
    finally:
        root.removeHandler(handler)
        handler.close()
    return summary


def _fit(study: CalibrationStudy, results_dir: Path, budget: int, n_jobs: int | None,
         pulse_numbers: tuple[int, ...] | None, progress: bool, label: str) -> dict:
    from scipy.optimize import least_squares

    from seattune.model.system import model_parameters

    problem = CalibrationProblem(study, n_jobs, pulse_numbers)
    defaults = {p.name: p.default for p in model_parameters(study.seat)}
    x0 = [v.to_internal(min(max(defaults[v.name], v.lower), v.upper)) for v in study.variables]
    lb, ub = zip(*(v.internal_bounds for v in study.variables))
    started = time.time()
    results_dir.mkdir(parents=True, exist_ok=True)
    progress_file = results_dir / "progress.json"
    bar = None
    if progress:
        from tqdm import tqdm

        from seattune.optimize._progress import bar_shape

        shape = bar_shape()  # a 0 x 0 terminal: a fixed 80 x 24 (tqdm would hide the bar)
        bar = tqdm(total=budget, desc=label, unit="eval", dynamic_ncols=not shape, disable=None,  # terminal only
                   **shape)

    def fun(x):
        if problem.n_evaluations >= budget:
            raise _BudgetSpent
        r = problem(x)
        cost, params, _ = problem.best
        elapsed = time.time() - started
        if problem.n_evaluations == 1:
            log.info("%s: %d pulses, %.2f s per evaluation: about %.0f min for %d evaluations",
                     label, len(problem.pulses), elapsed, elapsed * budget / 60, budget)
        _io.write_json(progress_file, {"evaluations": problem.n_evaluations, "budget": budget,
                                       "best_cost": cost, "best_parameters": params, "elapsed_s": elapsed})
        if bar is not None:
            bar.update(1)
            bar.set_postfix(best_cost=f"{cost:.3f}")
        return r

    x_start = np.array(x0)
    try:
        if study.method == "tpe+least_squares":
            x_start = _global_search(problem, study, x_start, fun, min(study.global_evaluations, budget))
        sol = least_squares(fun, x_start, bounds=(np.array(lb), np.array(ub)), method="trf",
                            diff_step=0.02, x_scale="jac", loss="linear", verbose=0)
        message = str(sol.message)
    except _BudgetSpent:
        message = f"stopped at the budget of {budget} evaluations (Jacobian evaluations included)"
    finally:
        if bar is not None:
            bar.close()
    cost, params, evs = problem.best
    summary = write_report(study, problem, params, evs, results_dir, sol_message=message,
                           elapsed_s=time.time() - started)
    summary["release_ms"] = release_time_ms(study.seat, params, study.release_pulse)
    summary["at_bounds"] = parameters_at_bounds(study, params)
    _io.write_json(results_dir / "summary.json", summary)
    return summary


def parameters_at_bounds(study: CalibrationStudy, params: Mapping[str, float], tol: float = 0.01) -> list[str]:
    """Design variables within ``tol`` of either bound (in internal coordinates, as a share of
    the range): the fit would go further if allowed."""
    out = []
    for v in study.variables:
        lo, hi = v.internal_bounds
        x = v.to_internal(params[v.name])
        if min(x - lo, hi - x) <= tol * (hi - lo):
            out.append(v.name)
    return out


def write_cross_validation_report(study: CalibrationStudy, params: Mapping[str, float], out_dir: Path,
                                  n_jobs: int | None) -> dict:
    """Median relative error per criterion on the fitted and on the held-out pulses, for the
    parameters fitted on ``study.fit_pulses`` (``errors.csv``, ``errors.json``)."""
    problem = CalibrationProblem(study, n_jobs)
    evs = problem.evaluate(params)
    crit = list(dict.fromkeys([*TARGET_CRITERIA, *problem.criteria]))
    rel = relative_errors(evs, problem.paper, crit)
    fitted = np.array([ev.number in study.fit_pulses for ev in evs])
    out = {c: {"fitted": float(np.nanmedian(rel[c][fitted])), "held_out": float(np.nanmedian(rel[c][~fitted]))}
           for c in crit}
    _io.write_csv(out_dir / "errors.csv", ["criterion", "median_relative_error_fitted", "median_relative_error_held_out"],
                  [[c, f"{v['fitted']:.4f}", f"{v['held_out']:.4f}"] for c, v in out.items()])
    doc = {"fit_pulses": list(study.fit_pulses), "held_out_pulses": [ev.number for ev in evs if ev.number not in study.fit_pulses],
           "median_relative_error": out}
    _io.write_json(out_dir / "errors.json", doc)
    return doc


def write_defaults_file(path: Path, study: CalibrationStudy, params: Mapping[str, float], summary: dict) -> None:
    """Write the model's default parameter file ``path`` from a calibration: every fitted parameter
    with unit, range and provenance (study, version, date, summary), atomically."""
    from seattune.model.system import declared_parameters

    decl = {p.name: p for p in declared_parameters(study.seat)}
    lines = [
        "# The model's default parameter file: written by the calibration study",
        f"# ({study.path.name}); do not edit by hand, rerun `seattune calibrate {study.path.as_posix()}`.",
        "",
        "[provenance]",
        f'study = "{study.name}"',
        f'study_file = "{study.path.as_posix()}"',
        f'package_version = "{__version__}"',
        f'date = "{_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}"',
        f'evaluations = {summary["evaluations"]}',
        f'cost = {summary["cost"]:.6g}',
        "",
        "[parameters]",
    ]
    for name, value in params.items():
        p = decl[name]
        lines.append(f'"{name}" = {{ value = {value:.6g}, unit = "{p.unit}" }}')
    _io.write_text(path, "\n".join(lines) + "\n")


def write_report(study, problem: CalibrationProblem, params, evaluations, results_dir: Path,
                 *, sol_message: str = "", elapsed_s: float = 0.0) -> dict:
    """CSV tables and figures of model against paper, per criterion and pulse."""
    results_dir.mkdir(parents=True, exist_ok=True)
    crit = list(dict.fromkeys([*TARGET_CRITERIA, *problem.criteria]))
    rows = []
    for ev in evaluations:
        for c in crit:
            m = ev.criteria.get(c, float("nan")) if ev.ok else float("nan")
            p = problem.paper[ev.pulse][c]
            rows.append([ev.number, ev.pulse, c, f"{m:.6g}", f"{p:.6g}", f"{(m / p - 1) if p else float('nan'):.4f}"])
    _io.write_csv(results_dir / "per_pulse.csv", ["pulse", "name", "criterion", "model", "paper", "relative_error"], rows)
    rel = relative_errors(evaluations, problem.paper, crit)
    summary_rows, medians = [], {}
    for c in crit:
        med = float(np.nanmedian(rel[c]))
        medians[c] = med
        m = np.array([ev.criteria.get(c, np.nan) for ev in evaluations])
        lo_hi = [ev.number for ev in evaluations]
        m16 = np.nanmean([v for v, n in zip(m, lo_hi) if n <= 11])
        m24 = np.nanmean([v for v, n in zip(m, lo_hi) if n >= 12])
        p16 = np.mean([problem.paper[ev.pulse][c] for ev in evaluations if ev.number <= 11])
        p24 = np.mean([problem.paper[ev.pulse][c] for ev in evaluations if ev.number >= 12])
        trend_ok = (np.sign(m24 - m16) == np.sign(p24 - p16))
        summary_rows.append([c, f"{med:.3f}", "yes" if (c in TARGET_CRITERIA and med <= 0.2) else ("-" if c not in TARGET_CRITERIA else "no"),
                             f"{m16:.4g}", f"{m24:.4g}", f"{p16:.4g}", f"{p24:.4g}", "yes" if trend_ok else "no"])
    _io.write_csv(results_dir / "summary.csv",
                  ["criterion", "median_relative_error", "target_met_le_0.2", "model_mean_pulses_1_11",
                   "model_mean_pulses_12_23", "paper_mean_pulses_1_11", "paper_mean_pulses_12_23", "trend_kept"],
                  summary_rows)
    disp_rows = []
    by_number = {ev.number: ev for ev in evaluations}
    for group in ("low_medium", "high", "all"):
        g = problem.groups[group]
        lo, hi = g["pulses"]
        evs = [by_number[k] for k in range(lo, hi + 1) if k in by_number and by_number[k].ok]
        if len(evs) < 2:  # no statistics of a group with fewer than two pulses evaluated
            continue
        for key, col in (("sp", "xsp_max_cm"), ("sb", "xsb_max_cm")):
            vals = np.array([ev.criteria[col] for ev in evs])
            for stat, val in (("min", vals.min()), ("max", vals.max()), ("mean", vals.mean()), ("std", vals.std(ddof=1))):
                ref = g[key][stat]
                disp_rows.append([group, key, stat, f"{val:.3f}", f"{ref:.3f}",
                                  f"{(val / ref - 1) if ref else float('nan'):.3f}"])
    _io.write_csv(results_dir / "displacements.csv", ["pulses", "quantity", "statistic", "model_cm", "paper_cm", "relative_error"], disp_rows)
    _plot_report(problem, evaluations, crit, results_dir)
    summary = {"evaluations": problem.n_evaluations, "cost": problem.best[0] if problem.best else float("nan"),
               "median_relative_error": medians, "parameters": dict(params), "message": sol_message,
               "elapsed_s": elapsed_s}
    _io.write_json(results_dir / "summary.json", summary)
    return summary


def _plot_report(problem, evaluations, crit, results_dir: Path) -> None:
    from seattune.optimize.calibration_plots import plot_model_vs_paper

    model = {c: [ev.criteria.get(c, np.nan) if ev.ok else np.nan for ev in evaluations] for c in crit}
    paper = {c: [problem.paper[ev.pulse][c] for ev in evaluations] for c in crit}
    fig = plot_model_vs_paper([ev.pulse for ev in evaluations], model, paper)
    _io.save_figure(fig, results_dir / "model_vs_paper.png", dpi=110)
