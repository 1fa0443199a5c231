"""The components refactor (issue #10) keeps every criterion of every pulse: both seats, the
default components, against tests/data/reference_criteria.json (written by
tests/data/make_reference_criteria.py). Exact since the architecture refactor (issue #21), which
must change no number: the file was rewritten from main before it (57 of 736 values had moved by
less than 1e-9 relative since issue #10), and a criterion now passes only if it is bit-identical."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from seattune.pulses.io import resolve_pulses
from seattune.simulation.batch import evaluate_pulses

REFERENCE = json.loads((Path(__file__).parent / "data" / "reference_criteria.json").read_text())["criteria"]


@pytest.mark.parametrize("seat", sorted(REFERENCE))
def test_every_criterion_of_every_pulse_unchanged(seat):
    pulses = resolve_pulses("all")
    assert sorted(p.name for p in pulses) == sorted(REFERENCE[seat])
    mismatches = []
    for ev in evaluate_pulses(seat, None, pulses):
        ref = REFERENCE[seat][ev.pulse]
        assert ev.ok, f"{seat} {ev.pulse}: {ev.error}"
        assert sorted(ev.criteria) == sorted(ref), f"{seat} {ev.pulse}: criteria names changed"
        for key, expected in ref.items():
            got = ev.criteria[key]
            if expected is None or (isinstance(expected, float) and math.isnan(expected)):
                ok = got is None or (isinstance(got, float) and math.isnan(got))
            else:
                ok = got == expected
            if not ok:
                mismatches.append(f"{ev.pulse}.{key}: {got!r} != {expected!r}")
    assert not mismatches, f"{seat}: {len(mismatches)} criteria changed, e.g. {mismatches[:5]}"
