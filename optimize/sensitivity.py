"""Sensitivities: which model and controller parameters matter for which criterion.

For one seat (and controller), a parameter set and a pulse set: the derivative of every
criterion of every pulse, of each pulse's Euro NCAP points, of the weighted score and of the
study objective (``score_plus_hpl_margin``, kind ``score_margin``: the score plus 0.1 x the headroom below the HPLs, uniform
pulse weights, the shipped objective) with respect to every model and controller parameter, by
reverse-mode AD through the smooth model (the model with the smoothing width as an input,
``ModelOptions(smoothing_input=True)``), normalised as percent change per percent change,
``(dy/dp) p / y``. Each pulse is taken at the smallest smoothing width of
:data:`SMOOTHING_LEVELS` at which its AD is a derivative at all: along a fixed random
direction the AD directional derivative of every quantity must equal the smooth model's own
central difference (:func:`_self_check`). Every row carries the pulse's width and whether the
pulse passed (a pulse that fails at every width has all its rows marked); the weighted score and
objective sum the pulses at their widths (their rows carry the largest width) and pass only if
every pulse does.

Each is checked against central differences of the EXACT model (hard switches) at relative
steps of 1 % and 2 % of the parameter: the exact derivative is called *resolvable* where the
two steps agree within 20 % (else the exact function is too rough or too flat at that scale,
and the exact column is reported but not trusted). A parameter whose value is 0 has no
percent change: its normalised sensitivity is empty and its absolute derivative is given.
Windows (NIC, rebound) and HrCt are the exact run's, held fixed (optimize/smooth_objective.py).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from seattune.errors import SimulationError
from seattune.optimize.smooth_objective import (_smooth_criteria, _smooth_margin, _smooth_model, _smooth_score,
                                                smooth_trajectory)
from seattune.scoring.euroncap import DEFAULT_PROTOCOL, load_protocol
from seattune.simulation.batch import evaluate_pulses
from seattune.simulation.simulator import SimulationOptions, Simulator, floor_velocity, pulse_inputs

SMOOTHING_LEVELS = (0.01, 0.03, 0.1)
"""Smoothing widths tried in turn on each pulse; its sensitivities are those of the first whose
AD passes the self-check (:func:`_self_check`). The smallest is the closest to the exact model:
on SN16 at the defaults AD agrees within 20 % with the exact central differences on 947 of
1072 resolvable checks at 0.01, 700 at 0.03 and 607 at 0.1. But at 0.01 the smooth closed
loop's tangent grows without bound on the severe pulses (`optimize/gradient.py`,
DEFAULT_SCHEDULE): on 12 of the 23 pulses (the 24 km/h ones, TR24's rebound velocity, SN20)
the AD sensitivities reach 1e21-1e144, where the smooth model's own differences are of order
1; at 0.03 none does."""

SENSITIVITY_EPS = SMOOTHING_LEVELS[0]
"""The first smoothing width tried (where the self-check passes, the one used)."""

SELF_CHECK_STEP = 1e-7
"""Relative step of the self-check's central difference (each parameter by 1e-7 of itself). The
check asks whether the AD is the smooth function's derivative at all, not whether that
derivative describes 1 % changes (the exact differences answer that): at eps 0.01 on SN16 the
smooth quantities are linear along the check's direction only below about 1e-6 (their central
differences at 1e-5 are up to 30 % off the AD, at 1e-7 within 0.1 %), while where the AD fails
(ISOSC24's NIC at 0.01: AD 7e95, differences -21.6 at both 1e-6 and 1e-7) the differences are
stable and the AD is not."""

SELF_CHECK_TOLERANCE = 0.05
"""The AD directional derivative and the smooth central difference agree within 5 % (of the
larger), plus 1e-7 of the quantity."""

MARGIN_WEIGHT = 0.1
REL_STEPS = (0.01, 0.02)
CRITERIA = ("NIC", "Nkm", "vr", "Fsh_pos", "Fsh_neg", "Ftn", "MyU", "FshL", "MyL", "T1a", "xsp_max_cm",
            "xsb_max_cm", "seatback_rot_max_deg")


@dataclass
class Row:
    """One sensitivity: d(quantity)/d(parameter) on one pulse from the smooth model's AD, with the
    exact model's central differences beside it."""

    quantity: str
    pulse: str
    parameter: str
    unit: str
    parameter_value: float
    value: float            # the smooth model's value at the pulse's eps
    exact_value: float      # the exact model's
    derivative: float       # d value / d parameter (AD, smooth)
    normalised: float       # percent per percent (AD, smooth); nan where p or value is 0
    exact_normalised: float  # central differences of the exact model at 1 %; nan where p is 0
    resolvable: bool        # the exact differences at 1 % and 2 % agree within 20 %
    eps: float = SENSITIVITY_EPS  # the smoothing width the pulse's AD was taken at
    ad_checked: bool = True      # the AD passed its self-check (the smooth model's own differences)


def _quantities(ts_exact, ch, lim, eps, protocol):
    crit = _smooth_criteria(ch, ts_exact, SimulationOptions().step_s, eps, protocol.criterion_windows)
    pts, cap = _smooth_score(crit, lim, eps)
    margin = cap * _smooth_margin(crit, lim, eps, "hpl")
    return crit, pts, margin


def _exact_quantities(evs, problem_weights, protocol):
    """{(quantity, pulse): value} of the exact evaluations (criteria, points, score, objective)."""
    from seattune.scoring.euroncap import hpl_margin

    out = {}
    score = objective = 0.0
    for w, ev in zip(problem_weights, evs):
        for c in CRITERIA:
            out[(c, ev.pulse)] = float(ev.criteria[c])
        pts = float(ev.score["points"])
        out[("points", ev.pulse)] = pts
        m = 0.0 if ev.score["capped"] else hpl_margin(ev.criteria, protocol.limit_sets[ev.limits])
        score += w * pts
        objective += w * (pts + MARGIN_WEIGHT * m)
    out[("score", "weighted")] = score
    out[("objective", "weighted")] = objective
    return out


def _pulse_sensitivity(seat: str, controller: str | None, params: dict, pulse, limits: str, protocol,
                       levels: tuple[float, ...], jit: bool) -> dict:
    """One pulse: the smooth quantities (CRITERIA, points, margin) and their Jacobian with
    respect to every model parameter by reverse-mode AD, at the first smoothing level of
    ``levels`` whose AD passes :func:`_self_check` (the last level if none does). The windows
    and HrCt are the exact run's. Runs in a worker process when the pulses are spread."""
    options = SimulationOptions()
    model = _smooth_model(seat, controller)
    names = [p.name for p in model.parameters if p.name != "smoothing.eps"]
    p0 = np.array(model.parameter_set({**params, "smoothing.eps": levels[0]}).vector())[: len(names)]
    P, E = ca.MX.sym("p", len(names)), ca.MX.sym("eps")
    p_full = ca.vertcat(P, E)
    t_end = options.n_steps * options.step_s
    traj = _trajectory(seat, controller, options, jit)
    X, Y = traj(ca.DM(model.initial_state()), p_full, ca.DM(pulse_inputs(pulse, options)))
    Y = ca.horzcat(Y, model.output_fn(X[:, -1], p_full, t_end, pulse.acceleration(t_end),
                                      floor_velocity(pulse, t_end)[0]))
    ch = {nm: Y[k, :] for k, nm in enumerate(model.outputs)}
    ts = Simulator.for_seat(seat, options=options, controller=controller).run(pulse, params).timeseries
    crit, pts, margin = _quantities(ts, ch, protocol.limit_sets[limits], E, protocol)
    out = ca.vertcat(*[crit[c] for c in CRITERIA], pts, margin)
    value = ca.Function("pulse_quantities", [P, E], [out])
    with_jacobian = ca.Function("pulse_sensitivity", [P, E], [out, ca.jacobian(out, P)], {"ad_weight": 1.0})
    _KEPT["jacobian"] = with_jacobian
    d = _check_direction(p0)
    for eps in levels:  # one graph, eps its input (a graph per eps took longer to build than to evaluate)
        v, J = (np.asarray(a) for a in with_jacobian(p0, eps))
        check = _self_check(lambda p: np.asarray(value(p, eps)).ravel(), p0, d, v.ravel(), J @ d)
        if check["passed"]:
            break
    return {"values": v.ravel(), "jacobian": J, "eps": eps, **check}


@functools.lru_cache(maxsize=4)
def _trajectory(seat: str, controller: str | None, options: SimulationOptions, jit: bool) -> ca.Function:
    """The smooth simulation, one per process, so that each pulse's Jacobian reuses the
    derivatives CasADi derived of it for the pulse before (see ``_KEPT``)."""
    return smooth_trajectory(seat, controller, options, jit)


_KEPT: dict = {}
"""The last pulse's Jacobian function. CasADi keeps the derivatives it derives of a function
(here the trajectory's reverse sweep and the filters') only while something holds them; held,
the next pulse's Jacobian builds in about 1 s instead of 6-7 s."""


def _pulses_sensitivity(seat, controller, params, jobs, protocol, levels, jit) -> list[dict]:
    """:func:`_pulse_sensitivity` of each (pulse, limit set) of ``jobs``, in turn, named."""
    return [{"pulse": pulse.name, **_pulse_sensitivity(seat, controller, params, pulse, limits, protocol, levels, jit)}
            for pulse, limits in jobs]


def _check_direction(p0: np.ndarray) -> np.ndarray:
    """The self-check's fixed direction: every parameter changed by +/- the same fraction of itself."""
    return p0 * np.random.default_rng(0).choice([-1.0, 1.0], size=p0.size)


def _self_check(value, p0: np.ndarray, d: np.ndarray, v0: np.ndarray, ad: np.ndarray) -> dict:
    """Is the AD the derivative of ``value`` at ``p0`` at all? Along the direction ``d``
    (:func:`_check_direction`) the AD directional derivative ``ad`` must equal the smooth
    model's own central difference at :data:`SELF_CHECK_STEP` (``v0`` the values at ``p0``) within
    :data:`SELF_CHECK_TOLERANCE`, for every quantity. Where the smooth closed loop's tangent
    grows without bound (small eps on severe pulses) the AD is many orders off and fails. One
    direction: it catches a blown-up or grossly wrong derivative, not an error confined to a
    parameter whose share of the directional derivative is small."""
    h = SELF_CHECK_STEP
    fd = (value(p0 + h * d) - value(p0 - h * d)) / (2 * h)
    scale = np.maximum(np.abs(ad), np.abs(fd))
    ok = np.isfinite(ad) & (np.abs(ad - fd) <= SELF_CHECK_TOLERANCE * scale + 1e-7 * (np.abs(v0) + 1e-9))
    return {"passed": bool(ok.all()), "quantity_ok": ok, "ad": ad}


def sensitivities(seat: str, params: dict, pulses, *, controller: str | None = None, protocol: str = DEFAULT_PROTOCOL,
                  levels: tuple[float, ...] = SMOOTHING_LEVELS, jit: bool = True, check_exact: bool = True,
                  n_jobs: int = 1, check_parameters=None) -> list[Row]:
    """Rows for every (quantity, pulse) and every model parameter (module docstring);
    ``levels``: the smoothing widths tried in turn on each pulse until its AD passes the self
    check; ``n_jobs``: worker processes for the pulses' AD and the exact checks;
    ``check_parameters``: the parameters whose exact differences are computed (default all)."""
    from joblib import Parallel, delayed

    proto = load_protocol(protocol)
    levels = tuple(float(e) for e in levels)
    model = _smooth_model(seat, controller)
    params_all = [p for p in model.parameters if p.name != "smoothing.eps"]
    names = [p.name for p in params_all]
    p0 = np.array(model.parameter_set({**params, "smoothing.eps": levels[0]}).vector())[: len(names)]
    evs = evaluate_pulses(seat, params, pulses, protocol=proto, controller=controller, n_jobs=n_jobs)
    bad = [ev for ev in evs if not ev.ok]
    if bad:
        raise SimulationError("; ".join(f"{ev.pulse}: {ev.error}" for ev in bad))
    jobs = [(pulse, ev.limits) for pulse, ev in zip(pulses, evs)]
    workers = max(1, min(n_jobs, len(jobs)))
    if workers == 1:
        per_pulse = _pulses_sensitivity(seat, controller, params, jobs, proto, levels, jit)
    else:  # one task a worker: loky restarts a worker whose memory grew between tasks (the graphs do)
        parts = Parallel(n_jobs=workers)(delayed(_pulses_sensitivity)(seat, controller, params, jobs[i::workers], proto,
                                                                      levels, jit) for i in range(workers))
        by_pulse = {r["pulse"]: r for part in parts for r in part}
        per_pulse = [by_pulse[pulse.name] for pulse, _ in jobs]
    weights = np.full(len(pulses), 1.0 / len(pulses))
    keys = [ev.pulse for ev in evs]
    values = [r["values"] for r in per_pulse]
    jacs = [r["jacobian"] for r in per_pulse]
    n = len(CRITERIA)
    smooth, deriv, eps_of, ok_of = {}, {}, {}, {}
    for pulse, r in zip(keys, per_pulse):
        for k, c in enumerate([*CRITERIA, "points"]):
            smooth[(c, pulse)], deriv[(c, pulse)] = r["values"][k], r["jacobian"][k]
            eps_of[(c, pulse)], ok_of[(c, pulse)] = r["eps"], r["passed"]
    all_ok = all(r["passed"] for r in per_pulse)
    widest = max(r["eps"] for r in per_pulse)
    smooth[("score", "weighted")] = sum(w * v[n] for w, v in zip(weights, values))
    deriv[("score", "weighted")] = sum(w * J[n] for w, J in zip(weights, jacs))
    smooth[("objective", "weighted")] = sum(w * (v[n] + MARGIN_WEIGHT * v[n + 1]) for w, v in zip(weights, values))
    deriv[("objective", "weighted")] = sum(w * (J[n] + MARGIN_WEIGHT * J[n + 1]) for w, J in zip(weights, jacs))
    for key in (("score", "weighted"), ("objective", "weighted")):
        eps_of[key], ok_of[key] = widest, all_ok
    exact0 = _exact_quantities(evs, weights, proto)
    fd = {h: {} for h in REL_STEPS}
    if check_exact:
        for j, name in enumerate(names):
            prm = params_all[j]
            if check_parameters is not None and name not in check_parameters:
                continue
            if p0[j] == 0 or not all(prm.lower <= p0[j] * (1 + s * h) <= prm.upper for h in REL_STEPS for s in (1, -1)):
                continue  # no percent step, or the steps leave the admissible range: not checked
            for h in REL_STEPS:
                e = {}
                for s in (1, -1):
                    evs_s = evaluate_pulses(seat, {**params, name: p0[j] * (1 + s * h)}, pulses, protocol=proto,
                                            controller=controller, n_jobs=n_jobs)
                    e[s] = _exact_quantities(evs_s, weights, proto) if all(x.ok for x in evs_s) else None
                if e[1] is None or e[-1] is None:
                    continue
                for key in exact0:  # d y / d ln p, divided by y: percent per percent
                    fd[h][(key, name)] = (e[1][key] - e[-1][key]) / (2 * h)
    rows = []
    for key, d in deriv.items():
        y, y_exact = float(smooth[key]), exact0[key]
        for j, prm in enumerate(params_all):
            dj = float(d[j])
            norm = dj * p0[j] / y if p0[j] != 0 and y != 0 else float("nan")
            a = fd[REL_STEPS[0]].get((key, prm.name))
            b = fd[REL_STEPS[1]].get((key, prm.name))
            ex = a / y_exact if a is not None and y_exact != 0 else float("nan")
            resolvable = (a is not None and b is not None and y_exact != 0 and max(abs(a), abs(b)) > 1e-9 * abs(y_exact)
                          and abs(a - b) <= 0.2 * max(abs(a), abs(b)))
            rows.append(Row(key[0], key[1], prm.name, prm.unit, float(p0[j]), y, y_exact, dj, norm, ex,
                            bool(resolvable), eps_of[key], ok_of[key]))
    return rows


HEADER = ["quantity", "pulse", "parameter", "unit", "parameter_value", "value", "exact_value", "derivative",
          "normalised_pct_per_pct", "exact_normalised_pct_per_pct", "exact_resolvable", "eps", "ad_self_check",
          "check"]
"""The CSV's columns; ``check`` is :func:`agreement`'s verdict (``exact_resolvable`` is False
both where the exact differences are unresolvable and where there are none: ``check`` tells
them apart)."""


def write_outputs(rows: list[Row], out_dir, title: str) -> dict:
    """sensitivities.csv, ranked.png (the objective's top parameters, and a criteria x
    parameters map) and summary.json."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from seattune import _io

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fmt = lambda x: "" if isinstance(x, float) and not np.isfinite(x) else (f"{x:.6g}" if isinstance(x, float) else x)
    _io.write_csv(out / "sensitivities.csv", HEADER,
                  [[fmt(getattr(r, f)) for f in ("quantity", "pulse", "parameter", "unit", "parameter_value", "value",
                                                 "exact_value", "derivative", "normalised", "exact_normalised",
                                                 "resolvable", "eps")] + ["passed" if r.ad_checked else "failed",
                                                                          agreement(r)]
                   for r in rows])
    obj = sorted((r for r in rows if r.quantity == "objective" and np.isfinite(r.normalised)),
                 key=lambda r: -abs(r.normalised))
    pulses = sorted({r.pulse for r in rows if r.pulse != "weighted"})
    fig = plot_ranked(rows, title)
    _io.save_figure(fig, out / "ranked.png", dpi=110)
    plt.close(fig)
    verdicts = [agreement(r) for r in rows]
    checked = [v for v in verdicts if v in ("agree", "disagree")]
    agree = [v for v in checked if v == "agree"]
    eps_by_pulse = {r.pulse: r.eps for r in rows if r.pulse != "weighted"}
    failed = sorted({r.pulse for r in rows if not r.ad_checked and r.pulse != "weighted"})
    summary = {"levels": list(SMOOTHING_LEVELS), "eps_by_pulse": eps_by_pulse, "ad_self_check_failed": failed,
               "pulses": pulses, "rows": len(rows),
               "objective_top": [{"parameter": r.parameter, "normalised": r.normalised,
                                  "exact_normalised": r.exact_normalised, "resolvable": r.resolvable,
                                  "ad_checked": r.ad_checked} for r in obj[:10]],
               "resolvable_checks": len(checked), "agree_within_20pct": len(agree)}
    _io.write_json(out / "summary.json", summary)
    return summary


def agreement(r: Row) -> str:
    """The row's smooth-against-exact check: ``agree`` (AD within 20 % of the exact central
    differences, + 1e-3), ``disagree`` (further apart), ``unresolved`` (the exact differences at
    1 % and 2 % disagree: no check) or ``unchecked`` (no exact differences: the parameter is 0,
    or its steps leave its range); ``ad_failed`` where the AD failed its self-check (not compared)."""
    if not r.ad_checked:
        return "ad_failed"
    if not (np.isfinite(r.normalised) and np.isfinite(r.exact_normalised)):
        return "unchecked"
    if not r.resolvable:
        return "unresolved"
    return "agree" if abs(r.normalised - r.exact_normalised) <= 0.2 * abs(r.exact_normalised) + 1e-3 else "disagree"


_MARK = {"agree": "", "disagree": " [AD != exact]", "unresolved": " [exact unresolved]", "unchecked": " [not checked]",
         "ad_failed": " [AD failed self-check]"}
_LABEL_COLOUR = {"agree": "black", "disagree": "tab:red", "unresolved": "0.45", "unchecked": "0.45",
                 "ad_failed": "tab:orange"}


def plot_ranked(rows: list[Row], title: str, n_top: int = 20):
    """Left: the objective's ``n_top`` largest AD sensitivities as bars, the exact differences
    as markers, each row's label saying its check (:func:`agreement`; red: AD and exact
    disagree, grey: not checkable). The axis spans the bars and the resolvable exact values; an
    unresolvable exact value beyond it is drawn as an arrow at the edge with its value, so noise
    does not dwarf the bars. Right: log10 of each criterion's |% per %| (mean over pulses) for
    the same parameters, a cell marked x where AD and exact disagree on most pulses and ? where
    the exact differences are unresolvable on most."""
    import matplotlib.pyplot as plt

    obj = sorted((r for r in rows if r.quantity == "objective" and np.isfinite(r.normalised)),
                 key=lambda r: -abs(r.normalised))[:n_top]
    top = [r.parameter for r in obj]
    pulses = sorted({r.pulse for r in rows if r.pulse != "weighted"})
    by = {(r.quantity, r.pulse, r.parameter): r for r in rows}
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(15, 7.4), gridspec_kw={"width_ratios": [1, 1.6]})
    shown = obj[::-1]
    yy = np.arange(len(shown))
    vals = np.array([r.normalised for r in shown])
    verdict = [agreement(r) for r in shown]
    ax1.barh(yy, vals, color=["tab:blue" if v >= 0 else "tab:red" for v in vals], alpha=0.8,
             label="AD, smooth model (blue: raises the objective)")
    trusted = [r.exact_normalised for r, v in zip(shown, verdict) if v in ("agree", "disagree")]
    span = np.concatenate([vals, trusted, [0.0]])
    lo, hi = float(np.min(span)), float(np.max(span))
    pad = 0.08 * (hi - lo or 1.0)
    lo, hi = lo - pad, hi + pad
    ax1.set_xlim(lo, hi)
    for y, r, v in zip(yy, shown, verdict):
        e = r.exact_normalised
        if not np.isfinite(e):
            continue
        if v in ("agree", "disagree"):
            ax1.plot(e, y, "k|", markersize=13, mew=2)
        elif lo <= e <= hi:
            ax1.plot(e, y, "|", color="0.6", markersize=13, mew=2)
        else:  # noise beyond the bars' scale: an arrow at the edge, with the value
            x = lo if e < lo else hi
            ax1.plot(x, y, "<" if e < lo else ">", color="0.6", markersize=6)
            ax1.annotate(f"{e:.2g}", (x, y), xytext=(6 if e < lo else -6, 0), textcoords="offset points",
                         ha="left" if e < lo else "right", va="center", fontsize=6.5, color="0.45")
    ax1.plot([], [], "k|", markersize=13, mew=2, label="exact, central differences (1 %), resolvable")
    ax1.plot([], [], "|", color="0.6", markersize=13, mew=2,
             label="exact, unresolvable (1 % and 2 % disagree); arrow: beyond the axis")
    ax1.set_yticks(yy, [r.parameter + _MARK[v] for r, v in zip(shown, verdict)], fontsize=7.5)
    for tick, v in zip(ax1.get_yticklabels(), verdict):
        tick.set_color(_LABEL_COLOUR[v])
    ax1.axvline(0, color="k", lw=0.5)
    ax1.set_xlabel("% change of the objective per % change of the parameter")
    ax1.set_title(f"objective (score_plus_hpl_margin): the {len(shown)} largest, ranked", fontsize=10)
    ax1.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.08), frameon=False)
    def mean_abs(c, prm):  # over the pulses whose AD passed its self-check
        vals = [abs(by[(c, p, prm)].normalised) for p in pulses if by[(c, p, prm)].ad_checked]
        return np.nanmean(vals) if vals else np.nan

    M = np.array([[mean_abs(c, prm) for prm in top] for c in CRITERIA])
    im = ax2.imshow(np.log10(np.maximum(M, 1e-4)), aspect="auto", cmap="viridis", vmin=-4, vmax=1)
    for i, c in enumerate(CRITERIA):
        for j, prm in enumerate(top):
            checks = [agreement(by[(c, p, prm)]) for p in pulses]
            for verdict_c, mark in (("disagree", "x"), ("unresolved", "?")):
                if sum(v == verdict_c for v in checks) > len(checks) / 2:
                    ax2.text(j, i, mark, ha="center", va="center", fontsize=8, color="white",
                             fontweight="bold")
    ax2.set_xticks(range(len(top)), top, rotation=70, ha="right", fontsize=7)
    ax2.set_yticks(range(len(CRITERIA)), CRITERIA, fontsize=8)
    passed = sum(all(r.ad_checked for r in rows if r.pulse == p) for p in pulses)
    ax2.set_title(f"each criterion, mean over the {passed} of {len(pulses)} pulse{'s' * (len(pulses) > 1)} whose AD "
                  "passed its self-check\nx: AD and exact disagree (> 20 %) on most pulses; ?: exact unresolvable on "
                  "most", fontsize=9)
    bar = fig.colorbar(im, ax=ax2)
    bar.set_label("log10 |% change of the criterion per % change of the parameter|")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig
