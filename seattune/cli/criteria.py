"""``seattune criteria``: whiplash criteria (and optionally points) of one time series: a CSV in
the schema or an ISO-MME sled test (``.mme`` file or its folder)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import click
import numpy as np

from seattune._io import json_safe, write_json
from seattune.cli._common import NON_NEGATIVE, check_output_file
from seattune.criteria import compute_criteria, read_timeseries_csv
from seattune.criteria.schema import TimeSeries
from seattune.criteria.whiplash import CONTACT_THRESHOLD_N, WINDOW_CHOICES, chosen_windows
from seattune.errors import InputError
from seattune.scoring import load_protocol, percent_of_capping, score
from seattune.scoring.euroncap import DEFAULT_PROTOCOL


@click.command("criteria")
@click.argument("timeseries", type=click.Path())
@click.option("--limits", "limit_set", default=None, metavar="SET",
              help="Limit set to score against (kaya2024: medium = SN16, high = TR24).")
@click.option("--protocol", default=DEFAULT_PROTOCOL, show_default=True, metavar="NAME_OR_TOML",
              help="Packaged protocol name or path to a protocol TOML file.")
@click.option("--contact-threshold", default=CONTACT_THRESHOLD_N, show_default=True, type=NON_NEGATIVE,
              help="Head-restraint contact while hr_force_n exceeds this (N).")
@click.option("--oc-lever", "oc_lever_m", type=click.FloatRange(0.0, 0.1), default=None,
              help="ISO-MME only: upper-neck load cell to occipital condyle lever in m "
                   "(default by dummy type: BioRID 0.01778).")
@click.option("--windows", "windows_choice", type=click.Choice(WINDOW_CHOICES), default="protocol",
              show_default=True, help="Evaluation windows: the protocol's (neck loads and T1 up to "
                                      "T-HRC(end)), or 'record': those over the whole record (NIC, Nkm, vr "
                                      "keep theirs; docs/criteria.md).")
@click.option("-o", "--output", callback=check_output_file, type=click.Path(dir_okay=False), default=None,
              help="Also write the JSON to this file.")
def criteria(timeseries: str, limit_set: str | None, protocol: str, contact_threshold: float,
             oc_lever_m: float | None, windows_choice: str, output: str | None) -> None:
    """Compute the whiplash criteria of TIMESERIES and print them as JSON.

    TIMESERIES is a time-series CSV (docs/criteria.md) or an ISO-MME test: its .mme file or the
    folder holding it, with the channel files in Channel/ (BioRID codes such as
    11NECKUP00BRFOXB; the upper-neck moment is transferred to the occipital condyle).

    MyU is the upper-neck moment at the occipital condyle; "upper_neck_moment" gives it at the
    load cell too (My_LC = My_OC + Fx d), as engineers compare both.

    With --limits, also the score (points, criterion points, capping, deduction) and each
    criterion as % of its capping limit. null stands for "not available": HrCt and the window
    it bounds when the head never touches the head restraint, NDI and seat travel when their
    channels are absent.
    """
    from seattune.criteria.isomme import LOAD_CELL_MY, OC_LEVER_M, find_mme, read_isomme

    windows = chosen_windows(windows_choice, load_protocol(protocol).criterion_windows)
    with warnings.catch_warnings(record=True) as caught:  # the reader's warnings too (ISO-MME channel count)
        warnings.simplefilter("always")
        if find_mme(timeseries) is not None:
            ts = read_isomme(timeseries, oc_lever_m=oc_lever_m)
        else:
            if oc_lever_m is not None:
                raise InputError("--oc-lever", f"{oc_lever_m} m given for {timeseries}, which is not an ISO-MME "
                                               "test: the lever applies to ISO-MME upper-neck load cells only")
            if Path(timeseries).is_dir():
                raise InputError(timeseries, "a folder without a .mme file: expected a time-series CSV or "
                                             "an ISO-MME test")
            ts = read_timeseries_csv(timeseries)
        crit = compute_criteria(ts, contact_threshold_n=contact_threshold, windows=windows).as_dict()
    if LOAD_CELL_MY in ts:  # ISO-MME: the load cell's own channel
        load_cell, how = np.asarray(ts[LOAD_CELL_MY]), f"the load cell channel of {timeseries}"
    else:  # a schema CSV holds the moment at the OC: back to the BioRID load cell
        load_cell = np.asarray(ts["upper_neck_my_nm"]) + OC_LEVER_M["BR"] * np.asarray(ts["upper_neck_fx_n"])
        how = f"My_OC + Fx * {OC_LEVER_M['BR']} m (the BioRID load cell to OC lever)"
    at_cell = {k: np.asarray(ts[k]) for k in ts}
    at_cell["upper_neck_my_nm"] = load_cell
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the same warnings as above
        my_cell = compute_criteria(TimeSeries(at_cell, source=ts.source), contact_threshold_n=contact_threshold,
                                   windows=windows).MyU
    result: dict[str, Any] = {"file": timeseries, "criteria": crit, "windows": windows_choice,
                              "upper_neck_moment": {
                                  "MyU": "at the occipital condyle (OC)", "MyU_oc_nm": crit["MyU"],
                                  "MyU_load_cell_nm": my_cell, "load_cell_from": how},
                              "warnings": [str(w.message) for w in caught]}
    if limit_set is not None:
        proto = load_protocol(protocol)
        if limit_set not in proto.limit_sets:
            raise InputError("--limits", f"{limit_set!r} is not a limit set of {proto.name}; "
                                         f"expected one of {', '.join(proto.limit_sets)}")
        limits = proto.limit_sets[limit_set]
        s = score(crit, limits)
        result["protocol"] = proto.name
        result["limits"] = limit_set
        result["score"] = {k: v for k, v in s.as_dict().items()}
        result["percent_of_capping"] = percent_of_capping(crit, limits)
    result = json_safe(result)
    if output is not None:
        write_json(output, result)
    click.echo(json.dumps(result, indent=2))
