"""``seattune validate neck-fit``: shipped neck against fitted neck on one corridor set, written
out with provenance (``results/validation/neck/`` is made by it; its README gives the command).

Writes into the output folder: ``neck_fit.toml`` (the fitted parameters, a parameter file the
``--params`` options read, with provenance and the factors against the shipped values),
``rating_shipped.json`` and ``rating.json`` (fitted), ``response_shipped.csv`` and
``response_fitted.csv``, and ``response_<tag>.png`` (both responses on the corridors; tag: the
T1 file's name less ``t1_pulse_``). Muscles off throughout (PMHS).
"""

from __future__ import annotations

import hashlib
from datetime import datetime, timezone
from pathlib import Path

import tomli_w

from seattune import __version__, _io
from seattune.simulation.corridors import read_corridors
from seattune.simulation.neck import (NeckOptions, NeckSimulator, plot_response, rate, rating_table,
                                      read_t1_accel, write_response)
from seattune.simulation.neck_fit import MID_WEIGHT, PEAK_WEIGHT, SEGMENT_WEIGHT, START, VARIABLES, fit


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def write_fit(t1_file: Path, corridor_file: Path, out_dir: Path, occupant: str = "m50") -> str:
    """Fit, write the files (module docstring) and return the printed report."""
    t1 = read_t1_accel(t1_file)
    corridors = read_corridors(corridor_file)
    sim = NeckSimulator(occupant, NeckOptions(muscles=False))
    shipped = sim.run(*t1)
    result = fit(sim, t1, corridors)
    fitted = sim.run(*t1, result["values"])
    r_shipped, r_fitted = rate(shipped, corridors), rate(fitted, corridors)
    out_dir.mkdir(parents=True, exist_ok=True)
    tag = Path(t1_file).stem.removeprefix("t1_pulse_")
    defaults = {p.name: p for p in sim.model.parameters}
    doc = {
        "provenance": {
            "command": f"seattune validate neck-fit --t1-accel {t1_file} --corridors {corridor_file} "
                       f"--out {out_dir}" + (f" --occupant {occupant}" if occupant != "m50" else ""),
            "package_version": __version__, "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "t1_accel": str(t1_file), "t1_accel_sha256": _sha256(t1_file),
            "corridors": str(corridor_file), "corridors_sha256": _sha256(corridor_file),
            "data_source": "Stemper et al. 2004 PMHS head-neck tests via saferhbm/validation (Apache-2.0)",
            "occupant": occupant, "muscles": "off", "gravity": "on",
            "method": "scipy.optimize.least_squares, 0-125 ms at 1 ms: distance outside the corridors, "
                      f"{MID_WEIGHT} x distance to the mid-lines, {PEAK_WEIGHT} x peak outside its band "
                      f"(head-T1 angle and retraction weight 1, segment angles {SEGMENT_WEIGHT}); "
                      "simulation/neck_fit.py",
            "start": dict(START),
            "cost": result["cost"], "evaluations": result["evaluations"], "status": result["status"],
            "at_bounds": result["at_bounds"],
            "bounds": {name: list(b) for name, _, _, b in VARIABLES},
            "note": "component fit of the passive (PMHS) neck; model/calibrated.toml is unchanged",
        },
        "parameters": {k: {"value": round(v, 6), "unit": defaults[k].unit, "shipped": defaults[k].default}
                       for k, v in result["values"].items()},
    }
    _io.write_text(out_dir / "neck_fit.toml", tomli_w.dumps(doc))
    _io.write_json(out_dir / "rating_shipped.json", {"parameters": "shipped (model/calibrated.toml)", **r_shipped})
    _io.write_json(out_dir / "rating.json", {"parameters": "neck_fit.toml", **r_fitted})
    write_response(out_dir / "response_shipped.csv", shipped)
    write_response(out_dir / "response_fitted.csv", fitted)
    plot_response({"shipped (calibrated.toml), muscles off": shipped, "fitted (neck_fit.toml)": fitted}, corridors,
                  out_dir / f"response_{tag}.png", title=f"Stemper 2004 head-neck, T1 pulse {Path(t1_file).name}")
    lines = ["shipped parameters (model/calibrated.toml), muscles off:", rating_table(r_shipped), "",
             "fitted parameters (neck_fit.toml), muscles off:", rating_table(r_fitted), "",
             "fitted values against shipped:"]
    lines += [f"  {k} = {v:.4g} {defaults[k].unit} (shipped {defaults[k].default:g}, x {v / defaults[k].default:.3g})"
              for k, v in result["values"].items()]
    lines.append(f"written to {out_dir}")
    return "\n".join(lines)
