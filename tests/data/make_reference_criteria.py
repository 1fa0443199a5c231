"""Write tests/data/reference_criteria.json: every criterion of every library pulse, both seats,
with the model defaults, as the model computed them before the components refactor (issue #10).

Run from the repository root: ``.venv/bin/python tests/data/make_reference_criteria.py``.
``tests/test_reference_criteria.py`` compares the current model to the file exactly
(bit for bit); regenerate it only when the physics is meant to change, and say so in the commit.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from seattune.pulses.io import resolve_pulses
from seattune.simulation.batch import evaluate_pulses

OUT = Path(__file__).with_name("reference_criteria.json")
SEATS = ("passive", "semiactive")


def reference() -> dict:
    pulses = resolve_pulses("all")
    out = {}
    for seat in SEATS:
        evs = evaluate_pulses(seat, None, pulses, n_jobs=2)
        out[seat] = {ev.pulse: (ev.criteria if ev.ok else {"error": ev.error}) for ev in evs}
    return out


if __name__ == "__main__":
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    doc = {"generated_from_commit": commit, "criteria": reference()}
    OUT.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    print(f"wrote {OUT}")
