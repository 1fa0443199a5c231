"""ISO-MME sled tests: a simulated run written as an ISO-MME test reads back to the same
criteria; units, filter classes, the OC transfer and missing channels are handled as documented."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from click.testing import CliRunner

from seattune.cli import cli
from seattune.criteria import compute_criteria, write_timeseries_csv
from seattune.criteria.isomme import WRITE_CODES, read_isomme, write_isomme
from seattune.errors import InputError


@pytest.fixture(scope="module")
def run():
    from seattune.pulses.library import get_pulse
    from seattune.simulation.simulator import SimulationOptions, Simulator

    sim = Simulator.for_seat("passive", options=SimulationOptions(duration_s=0.2))
    return sim.run(get_pulse("SN16")).timeseries


def _channel_file(folder, code):
    for p in (folder / "Channel").iterdir():
        if p.suffix != ".chn" and f"Channel code                :{code}" in p.read_text():
            return p
    raise AssertionError(code)


EURO_NCAP = ("NIC", "Nkm", "vr", "Fsh_pos", "Fsh_neg", "Ftn", "MyU", "FshL", "MyL", "T1a", "HrCt")


def _close(a, b):
    return all(a[k] == pytest.approx(b[k], rel=1e-9, abs=1e-9) for k in EURO_NCAP)


def test_simulated_run_round_trips_to_the_same_criteria(tmp_path, run):
    mme = write_isomme(tmp_path / "test", run)
    back = read_isomme(tmp_path / "test")
    got = compute_criteria(back).as_dict()
    assert _close(got, compute_criteria(run).as_dict())
    # NDI and seat travel have no ISO-MME channel in CODE_MAP: not available, not invented;
    # seatback rotation has one (SEBA...ANY, the high set's deduction needs it)
    assert all(got[k] is None for k in got if k not in EURO_NCAP + ("seatback_rot_max_deg",))
    assert got["seatback_rot_max_deg"] == pytest.approx(compute_criteria(run).seatback_rot_max_deg, rel=1e-12)
    assert got["seatback_rot_max_deg"] > 1.0
    # the file holds the load-cell moment, My_OC + Fx * 0.01778 m, as a BioRID records it
    lines = _channel_file(tmp_path / "test", WRITE_CODES["upper_neck_my_nm"]).read_text().splitlines()
    stored = np.array([float(x) for x in lines if ":" not in x])
    assert stored == pytest.approx(run["upper_neck_my_nm"] + 0.01778 * run["upper_neck_fx_n"], rel=1e-12, abs=1e-12)
    assert back["upper_neck_my_nm"] == pytest.approx(run["upper_neck_my_nm"], abs=1e-9)
    assert read_isomme(mme)["upper_neck_fx_n"] == pytest.approx(run["upper_neck_fx_n"])


def test_cli_reads_isomme_like_csv(tmp_path, run):
    write_isomme(tmp_path / "test", run)
    csv_path = tmp_path / "run.csv"
    write_timeseries_csv(csv_path, run)
    res_mme = CliRunner().invoke(cli, ["criteria", str(tmp_path / "test" / "SEATTUNE.mme"), "--limits", "medium"])
    res_csv = CliRunner().invoke(cli, ["criteria", str(csv_path), "--limits", "medium"])
    assert res_mme.exit_code == 0 and res_csv.exit_code == 0, res_mme.output
    a, b = json.loads(res_mme.output), json.loads(res_csv.output)
    assert _close(a["criteria"], b["criteria"]) and a["score"]["points"] == pytest.approx(b["score"]["points"])
    res_dir = CliRunner().invoke(cli, ["criteria", str(tmp_path / "test")])
    assert res_dir.exit_code == 0 and _close(json.loads(res_dir.output)["criteria"], b["criteria"])


def test_other_units_and_filter_classes(tmp_path, run):
    write_isomme(tmp_path / "t", run)
    head = _channel_file(tmp_path / "t", WRITE_CODES["head_ax_m_s2"])
    text = head.read_text()
    header = [ln for ln in text.splitlines() if ":" in ln]
    data = (run["head_ax_m_s2"] / 9.80665).tolist()
    head.write_text("\n".join(ln.replace(":m/s**2", ":g") for ln in header) + "\n"
                    + "".join(f"{v!r}\n" for v in data))
    # a CFC 60 copy of the same channel with other values must not be taken over the raw one
    filtered = head.with_suffix(".099")
    filtered.write_text("\n".join(ln.replace("BRACX0", "BRACXD").replace(":m/s**2", ":g") for ln in header)
                        + "\n" + "".join("0.0\n" for _ in data))
    back = read_isomme(tmp_path / "t")
    assert back["head_ax_m_s2"] == pytest.approx(run["head_ax_m_s2"], rel=1e-12)
    head.write_text(head.read_text().replace(":g\n", ":furlong\n"))
    with pytest.raises(InputError, match=r"'furlong' for channel 11HEAD0000BRACX0 \(AC\): expected one of"):
        read_isomme(tmp_path / "t")


def test_missing_channel_is_a_one_line_error_naming_it(tmp_path, run):
    write_isomme(tmp_path / "t", run)
    _channel_file(tmp_path / "t", WRITE_CODES["upper_neck_my_nm"]).unlink()
    res = CliRunner().invoke(cli, ["criteria", str(tmp_path / "t")])
    assert res.exit_code == 2
    message = res.output.strip()
    assert "\n" not in message and "Traceback" not in message
    assert "upper_neck_my_nm" in message and "NECKUP00..MOY" in message and "SEATTUNE.mme" in message


def test_unknown_dummy_needs_a_lever_and_lever_only_for_isomme(tmp_path, run):
    write_isomme(tmp_path / "t", run)
    for code in ("upper_neck_fx_n", "upper_neck_my_nm"):
        p = _channel_file(tmp_path / "t", WRITE_CODES[code])
        p.write_text(p.read_text().replace("BR", "H3"))
    res = CliRunner().invoke(cli, ["criteria", str(tmp_path / "t")])
    assert res.exit_code == 2 and "'H3'" in res.output and "--oc-lever" in res.output
    res = CliRunner().invoke(cli, ["criteria", str(tmp_path / "t"), "--oc-lever", "0.0195"])
    assert res.exit_code == 0, res.output
    expected = run["upper_neck_my_nm"] + (0.01778 - 0.0195) * run["upper_neck_fx_n"]
    assert read_isomme(tmp_path / "t", oc_lever_m=0.0195)["upper_neck_my_nm"] == pytest.approx(expected, abs=1e-9)
    csv_path = tmp_path / "run.csv"
    write_timeseries_csv(csv_path, run)
    res = CliRunner().invoke(cli, ["criteria", str(csv_path), "--oc-lever", "0.02"])
    assert res.exit_code == 2 and re.search(r"--oc-lever.*not an ISO-MME", res.output)
