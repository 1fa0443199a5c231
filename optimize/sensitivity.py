"""Sensitivities: which model and controller parameters matter for which criterion.

For one seat (and controller), a parameter set and a pulse set: the derivative of every
criterion of every pulse, of each pulse's Euro NCAP points, of the weighted score and of the
study objective (``score_plus_hpl_margin``, kind ``score_margin``: the score plus 0.1 x the headroom below the HPLs, uniform
pulse weights, the shipped objective) with respect to every model parameter, by reverse-mode AD
through the smooth model (the model with the smoothing width as an input,
``ModelOptions(smoothing_input=True)``) at the small smoothing :data:`SENSITIVITY_EPS`,
normalised as percent change per percent change, ``(dy/dp) p / y``.

Each is checked against central differences of the EXACT model (hard switches) at relative
steps of 1 % and 2 % of the parameter: the exact derivative is called *resolvable* where the
two steps agree within 20 % (else the exact function is too rough or too flat at that scale,
and the exact column is reported but not trusted). A parameter whose value is 0 has no
percent change: its normalised sensitivity is empty and its absolute derivative is given.
Windows (NIC, rebound) and HrCt are the exact run's, held fixed (optimize/smooth_objective.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from seattune.optimize.smooth_objective import (_smooth_criteria, _smooth_margin, _smooth_model, _smooth_score,
                                                smooth_trajectory)
from seattune.scoring.euroncap import DEFAULT_PROTOCOL, load_protocol
from seattune.simulation.batch import evaluate_pulses
from seattune.simulation.simulator import SimulationOptions, Simulator, floor_velocity, pulse_inputs

SENSITIVITY_EPS = 0.01
"""Smoothing width of the sensitivities: small enough that the smooth criteria are within a few
percent of the exact ones at the paper's parameters (results/gradient/eps_scan.json), where
the gradient is that of the exact model's trend rather than of its smoothing."""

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
    value: float            # the smooth model's value at SENSITIVITY_EPS
    exact_value: float      # the exact model's
    derivative: float       # d value / d parameter (AD, smooth)
    normalised: float       # percent per percent (AD, smooth); nan where p or value is 0
    exact_normalised: float  # central differences of the exact model at 1 %; nan where p is 0
    resolvable: bool        # the exact differences at 1 % and 2 % agree within 20 %


def _quantities(ev_exact, ts_exact, ch, lim, eps, protocol):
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


def sensitivities(seat: str, params: dict, pulses, *, controller: str | None = None, protocol: str = DEFAULT_PROTOCOL,
                  eps: float = SENSITIVITY_EPS, jit: bool = True, check_exact: bool = True,
                  n_jobs: int = 1, check_parameters=None) -> list[Row]:
    """Rows for every (quantity, pulse) and every model parameter (module docstring);
    ``check_parameters``: the parameters whose exact differences are computed (default all)."""
    proto = load_protocol(protocol)
    options = SimulationOptions()
    model = _smooth_model(seat, controller)
    params_all = [p for p in model.parameters if p.name != "smoothing.eps"]
    names = [p.name for p in params_all]
    pset = model.parameter_set({**params, "smoothing.eps": eps})
    p0 = np.array(pset.vector())[: len(names)]
    traj = smooth_trajectory(seat, controller, options, jit)
    sim_exact = Simulator.for_seat(seat, options=options, controller=controller)
    evs = evaluate_pulses(seat, params, pulses, protocol=proto, controller=controller, n_jobs=n_jobs)
    bad = [ev for ev in evs if not ev.ok]
    if bad:
        raise RuntimeError("; ".join(f"{ev.pulse}: {ev.error}" for ev in bad))
    weights = np.full(len(pulses), 1.0 / len(pulses))
    P = ca.MX.sym("p", len(names))
    p_full = ca.vertcat(P, eps)
    values, jacs, keys = [], [], []
    t_end = options.n_steps * options.step_s
    for pulse, ev in zip(pulses, evs):
        X, Y = traj(ca.DM(model.initial_state()), p_full, ca.DM(pulse_inputs(pulse, options)))
        Y = ca.horzcat(Y, model.output_fn(X[:, -1], p_full, t_end, pulse.acceleration(t_end),
                                          floor_velocity(pulse, t_end)[0]))
        ch = {nm: Y[k, :] for k, nm in enumerate(model.outputs)}
        ts = sim_exact.run(pulse, params).timeseries
        crit, pts, margin = _quantities(ev, ts, ch, proto.limit_sets[ev.limits], eps, proto)
        out = ca.vertcat(*[crit[c] for c in CRITERIA], pts, margin)
        f = ca.Function("pulse_sensitivity", [P], [out, ca.jacobian(out, P)], {"ad_weight": 1.0})
        v, J = f(p0)
        values.append(np.asarray(v).ravel())
        jacs.append(np.asarray(J))
        keys.append(ev.pulse)
    smooth, deriv = {}, {}
    score_v = sum(w * v[len(CRITERIA)] for w, v in zip(weights, values))
    obj_v = sum(w * (v[len(CRITERIA)] + MARGIN_WEIGHT * v[len(CRITERIA) + 1]) for w, v in zip(weights, values))
    score_d = sum(w * J[len(CRITERIA)] for w, J in zip(weights, jacs))
    obj_d = sum(w * (J[len(CRITERIA)] + MARGIN_WEIGHT * J[len(CRITERIA) + 1]) for w, J in zip(weights, jacs))
    for pulse, v, J in zip(keys, values, jacs):
        for k, c in enumerate(CRITERIA):
            smooth[(c, pulse)], deriv[(c, pulse)] = v[k], J[k]
        smooth[("points", pulse)], deriv[("points", pulse)] = v[len(CRITERIA)], J[len(CRITERIA)]
    smooth[("score", "weighted")], deriv[("score", "weighted")] = score_v, score_d
    smooth[("objective", "weighted")], deriv[("objective", "weighted")] = obj_v, obj_d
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
                            bool(resolvable)))
    return rows


HEADER = ["quantity", "pulse", "parameter", "unit", "parameter_value", "value", "exact_value", "derivative",
          "normalised_pct_per_pct", "exact_normalised_pct_per_pct", "exact_resolvable"]


def write_outputs(rows: list[Row], out_dir, title: str) -> dict:
    """sensitivities.csv, ranked.png (the objective's and the score's top parameters, and a
    criteria x parameters map) and summary.json."""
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
                                                 "resolvable")] for r in rows])
    obj = sorted((r for r in rows if r.quantity == "objective" and np.isfinite(r.normalised)),
                 key=lambda r: -abs(r.normalised))
    pulses = sorted({r.pulse for r in rows if r.pulse != "weighted"})
    fig = plot_ranked(rows, title)
    _io.save_figure(fig, out / "ranked.png", dpi=110)
    plt.close(fig)
    verdicts = [agreement(r) for r in rows]
    checked = [v for v in verdicts if v in ("agree", "disagree")]
    agree = [v for v in checked if v == "agree"]
    summary = {"eps": SENSITIVITY_EPS, "pulses": pulses, "rows": len(rows),
               "objective_top": [{"parameter": r.parameter, "normalised": r.normalised,
                                  "exact_normalised": r.exact_normalised, "resolvable": r.resolvable} for r in obj[:10]],
               "resolvable_checks": len(checked), "agree_within_20pct": len(agree)}
    _io.write_json(out / "summary.json", summary)
    return summary


def agreement(r: Row) -> str:
    """The row's smooth-against-exact check: ``agree`` (AD within 20 % of the exact central
    differences, + 1e-3), ``disagree`` (further apart), ``unresolved`` (the exact differences at
    1 % and 2 % disagree: no check) or ``unchecked`` (no exact differences: the parameter is 0,
    or its steps leave its range)."""
    if not (np.isfinite(r.normalised) and np.isfinite(r.exact_normalised)):
        return "unchecked"
    if not r.resolvable:
        return "unresolved"
    return "agree" if abs(r.normalised - r.exact_normalised) <= 0.2 * abs(r.exact_normalised) + 1e-3 else "disagree"


_MARK = {"agree": "", "disagree": " [AD != exact]", "unresolved": " [exact unresolved]", "unchecked": " [not checked]"}
_LABEL_COLOUR = {"agree": "black", "disagree": "tab:red", "unresolved": "0.45", "unchecked": "0.45"}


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
    M = np.array([[np.nanmean([abs(by[(c, p, prm)].normalised) for p in pulses]) for prm in top] for c in CRITERIA])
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
    ax2.set_title(f"each criterion, mean over {len(pulses)} pulse{'s' * (len(pulses) > 1)}: x AD and exact disagree "
                  "(> 20 %), ? exact unresolvable", fontsize=9)
    bar = fig.colorbar(im, ax=ax2)
    bar.set_label("log10 |% change of the criterion per % change of the parameter|")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig
