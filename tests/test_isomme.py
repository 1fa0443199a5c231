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


def _set_channel(folder, code, new_code=None, data=None, header_edit=None):
    """Rewrite one channel file of a written test: its code, its samples, its header lines."""
    p = _channel_file(folder, code)
    lines = p.read_text().splitlines()
    header = [ln for ln in lines if ":" in ln]
    values = [ln for ln in lines if ":" not in ln]
    if new_code is not None:
        header = [ln.replace(code, new_code) for ln in header]
    if header_edit is not None:
        header = header_edit(header)
    if data is not None:
        values = [v if isinstance(v, str) else repr(float(v)) for v in data]
    p.write_text("\n".join(header) + "\n" + "\n".join(values) + "\n")
    return p


def _extra_channel(folder, name, code, unit, values, header=None):
    lines = [f"{'Channel code':<28}:{code}", f"{'Unit':<28}:{unit}"] + (header or [
        f"{'Time of first sample':<28}:0.0", f"{'Sampling interval':<28}:0.0001"])
    (folder / "Channel" / name).write_text("\n".join(lines + [str(v) for v in values]) + "\n")


def test_high_limits_score_an_isomme_test_with_its_seatback_rotation(tmp_path, run):
    write_isomme(tmp_path / "t", run)
    csv_path = tmp_path / "run.csv"
    write_timeseries_csv(csv_path, run)
    res_mme = CliRunner().invoke(cli, ["criteria", str(tmp_path / "t"), "--limits", "high"])
    res_csv = CliRunner().invoke(cli, ["criteria", str(csv_path), "--limits", "high"])
    assert res_mme.exit_code == 0 and res_csv.exit_code == 0, res_mme.output
    a, b = json.loads(res_mme.output), json.loads(res_csv.output)
    assert a["criteria"]["seatback_rot_max_deg"] == pytest.approx(b["criteria"]["seatback_rot_max_deg"], rel=1e-12)
    assert a["score"]["points"] == pytest.approx(b["score"]["points"]) and a["score"]["max_points"] == 3.0
    # a channel holding the absolute angle (design angle 25 deg, in rad) reads as the rotation from T0
    rot = np.asarray(run["seatback_rot_deg"])
    _set_channel(tmp_path / "t", WRITE_CODES["seatback_rot_deg"], data=np.radians(rot + 25.0),
                 header_edit=lambda h: [ln.replace(":deg", ":rad") for ln in h])
    back = read_isomme(tmp_path / "t")
    assert back["seatback_rot_deg"] == pytest.approx(rot - rot[np.flatnonzero(run.time >= 0)[0]], abs=1e-9)


def test_novalue_only_matters_in_a_used_channel(tmp_path, run):
    write_isomme(tmp_path / "t", run)
    n = len(run.time)
    # an unused channel (chest acceleration) with NOVALUE samples and an unknown unit: ignored
    _extra_channel(tmp_path / "t", "SEATTUNE.050", "11CHST0000BRACX0", "furlong", ["NOVALUE"] * n)
    assert _close(compute_criteria(read_isomme(tmp_path / "t")).as_dict(), compute_criteria(run).as_dict())
    # NOVALUE in a used channel: one line naming the channel, the sample and the file
    data = [repr(float(v)) for v in run["upper_neck_fz_n"]]
    data[41] = "NOVALUE"
    _set_channel(tmp_path / "t", WRITE_CODES["upper_neck_fz_n"], data=data)
    res = CliRunner().invoke(cli, ["criteria", str(tmp_path / "t")])
    assert res.exit_code == 2
    line = res.output.strip()
    assert "\n" not in line and "11NECKUP00BRFOZ0" in line and "sample 42" in line and "'NOVALUE'" in line


def test_explicit_time_channel(tmp_path, run):
    write_isomme(tmp_path / "t", run)
    _extra_channel(tmp_path / "t", "SEATTUNE.040", "10TIRS000000TI00", "s", [repr(float(t)) for t in run.time],
                   header=[f"{'Number of samples':<28}:{len(run.time)}"])

    def explicit(header):
        kept = [ln for ln in header if not ln.startswith(("Time of first sample", "Sampling interval"))]
        return kept + [f"{'Reference channel':<28}:explicit", f"{'Reference channel name':<28}:10TIRS000000TI00"]

    for code in WRITE_CODES.values():
        _set_channel(tmp_path / "t", code, header_edit=explicit)
    back = read_isomme(tmp_path / "t")
    assert back.time == pytest.approx(run.time, abs=1e-12)
    assert _close(compute_criteria(back).as_dict(), compute_criteria(run).as_dict())
    # a time channel that is not uniform is refused, naming it
    _extra_channel(tmp_path / "t", "SEATTUNE.040", "10TIRS000000TI00", "s",
                   [repr(float(t) + (1e-5 if i == 7 else 0.0)) for i, t in enumerate(run.time)], header=[])
    with pytest.raises(InputError, match=r"time channel 10TIRS000000TI00: steps .* expected uniform"):
        read_isomme(tmp_path / "t")


def test_headcg_codes_and_t1_left_right_mean(tmp_path, run):
    write_isomme(tmp_path / "t", run)
    for name in ("head_ax_m_s2", "head_vx_rel_m_s"):
        code = WRITE_CODES[name]
        _set_channel(tmp_path / "t", code, new_code=code.replace("HEAD0000", "HEADCG00"))
    t1 = np.asarray(run["t1_ax_m_s2"])
    wobble = 30.0 * np.sin(2 * np.pi * 40.0 * run.time)  # left and right differ by a rotation's share
    _set_channel(tmp_path / "t", WRITE_CODES["t1_ax_m_s2"], new_code="11THSP01LEBRACX0", data=t1 + wobble)
    _extra_channel(tmp_path / "t", "SEATTUNE.060", "11THSP01RIBRACX0", "m/s**2", [repr(float(v)) for v in t1 - wobble],
                   header=[f"{'Time of first sample':<28}:{float(run.time[0])!r}", f"{'Sampling interval':<28}:{run.dt!r}"])
    back = read_isomme(tmp_path / "t")
    assert back["t1_ax_m_s2"] == pytest.approx(t1, abs=1e-9)  # the mean of left and right
    assert back["head_ax_m_s2"] == pytest.approx(run["head_ax_m_s2"])
    assert _close(compute_criteria(back).as_dict(), compute_criteria(run).as_dict())
    (tmp_path / "t" / "Channel" / "SEATTUNE.060").unlink()  # one side only: that side
    assert read_isomme(tmp_path / "t")["t1_ax_m_s2"] == pytest.approx(t1 + wobble, abs=1e-9)


def test_upper_neck_moment_at_the_oc_and_at_the_load_cell(tmp_path, run):
    from seattune.criteria.filters import cfc_filter
    from seattune.criteria.whiplash import contact_window

    write_isomme(tmp_path / "t", run)
    csv_path = tmp_path / "run.csv"
    write_timeseries_csv(csv_path, run)
    stored = [float(x) for x in _channel_file(tmp_path / "t", WRITE_CODES["upper_neck_my_nm"]).read_text().splitlines()
              if ":" not in x]
    i0 = int(np.flatnonzero(run.time >= 0)[0])
    end = contact_window(run.time, run["hr_force_n"])[1]
    expected = np.abs(cfc_filter(np.array(stored), run.dt, 600)[i0:end + 1]).max()  # the file's own moment
    for path in (tmp_path / "t", csv_path):
        res = CliRunner().invoke(cli, ["criteria", str(path)])
        assert res.exit_code == 0, res.output
        m = json.loads(res.output)["upper_neck_moment"]
        assert m["MyU"] == "at the occipital condyle (OC)"
        assert m["MyU_oc_nm"] == json.loads(res.output)["criteria"]["MyU"]
        assert m["MyU_load_cell_nm"] == pytest.approx(expected, rel=1e-9)
        assert m["MyU_load_cell_nm"] < m["MyU_oc_nm"]


def test_windows_record_takes_the_neck_loads_over_the_whole_record(tmp_path, run):
    from seattune.criteria.filters import cfc_filter

    csv_path = tmp_path / "run.csv"
    write_timeseries_csv(csv_path, run)
    default = json.loads(CliRunner().invoke(cli, ["criteria", str(csv_path)]).output)
    res = CliRunner().invoke(cli, ["criteria", str(csv_path), "--windows", "record"])
    assert res.exit_code == 0, res.output
    rec = json.loads(res.output)
    assert rec["windows"] == "record" and default["windows"] == "protocol"
    i0 = int(np.flatnonzero(run.time >= 0)[0])
    fx = cfc_filter(np.asarray(run["upper_neck_fx_n"]), run.dt, 600)[i0:]
    my_l = cfc_filter(np.asarray(run["lower_neck_my_nm"]), run.dt, 600)[i0:]
    assert rec["criteria"]["Fsh_pos"] == pytest.approx(max(fx.max(), 0.0), rel=1e-12)
    assert rec["criteria"]["MyL"] == pytest.approx(np.abs(my_l).max(), rel=1e-12)
    for k in ("NIC", "Nkm", "vr", "HrCt"):  # their windows are the texts' (or the rebound), not ours
        assert rec["criteria"][k] == default["criteria"][k]
    assert default["criteria"]["Fsh_pos"] == compute_criteria(run).Fsh_pos  # the default is unchanged
    bad = CliRunner().invoke(cli, ["criteria", str(csv_path), "--windows", "all"])
    assert bad.exit_code == 2
