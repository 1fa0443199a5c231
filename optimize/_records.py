"""What a trial records in the storage, kept small: its constraints where Optuna's samplers and
optuna-dashboard find them, and its per-pulse results in a compact form."""

from __future__ import annotations

import optuna


def record_constraints(trial: optuna.Trial, names, values) -> None:
    """Record a trial's constraint values (feasible when all are <= 0) where Optuna's samplers and
    optuna-dashboard find them: Optuna >= 5 reads ``Trial.constraints`` from the system
    attribute ``constraints`` (a list, the format optuna-dashboard 0.21 shows) and from the named
    keys ``set_constraint`` writes; both at once would count each constraint twice (the GP
    sampler models each), so the list alone is written, and the names, in the same order, are
    the study's user attribute ``constraint_names``."""
    values = [float(v) for v in values]
    trial.storage.set_trial_system_attr(trial._trial_id, "constraints", values)
    trial.set_user_attr("constraints", dict(zip(names, values)))


DETAIL_PULSES = ("SN16", "TR24")
"""Pulses whose full criteria a trial keeps (the two Euro NCAP pulses, for the per-criterion
comparison of ``tune`` and ``status``); the others keep their points only."""


def compact_pulses(ev) -> dict:
    """A trial's per-pulse results in a few hundred bytes (the full criteria of 23 pulses are
    14 KB a trial, which floods optuna-dashboard): name, limit set and Euro NCAP points per
    pulse, column by column, and the criteria of :data:`DETAIL_PULSES` only. ``export``
    recomputes every criterion from the parameters."""
    return {"name": [p.pulse for p in ev.pulses], "limits": [p.limits for p in ev.pulses],
            "points": [round(float(p.score.get("points", float("nan"))), 4) for p in ev.pulses],
            "criteria": {p.pulse: {k: (None if v is None else float(f"{v:.6g}")) for k, v in p.criteria.items()}
                         for p in ev.pulses if p.pulse.split("@")[0] in DETAIL_PULSES and p.criteria}}


def pulse_records(recorded) -> list[dict]:
    """The per-pulse records of a trial's ``pulses`` attribute as a list of dicts (``name``,
    ``limits``, ``score`` and, for :data:`DETAIL_PULSES`, ``criteria``); accepts the compact
    column form of :func:`compact_pulses` and the older list of dicts."""
    if not recorded:
        return []
    if isinstance(recorded, list):
        return recorded
    crit = recorded.get("criteria", {})
    return [{"name": n, "limits": lim, "score": pts, **({"criteria": crit[n]} if n in crit else {})}
            for n, lim, pts in zip(recorded["name"], recorded["limits"], recorded["points"])]
