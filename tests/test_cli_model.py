"""The simulate and evaluate commands, end to end, and their errors on bad input."""

from __future__ import annotations

import csv
import json

from click.testing import CliRunner

from seattune.cli import cli
from seattune.criteria.schema import read_timeseries_csv
from seattune.criteria.whiplash import CRITERIA_COLUMNS, CRITERIA_KEYS, compute_criteria


def test_simulate_writes_timeseries_criteria_and_figures(tmp_path):
    out = tmp_path / "sim"
    res = CliRunner().invoke(cli, ["simulate", "--seat", "semiactive", "--pulse", "SN16", "--out", str(out),
                                   "--compare"])
    assert res.exit_code == 0, res.output
    for name in ("timeseries.csv", "criteria.json", "upper_neck_loads.png", "seatpan_velocity.png",
                 "damper.png", "posture.png"):
        assert (out / name).stat().st_size > 0, name
    doc = json.loads((out / "criteria.json").read_text())
    # the written time series is the documented schema: criteria recomputed from it agree
    again = compute_criteria(read_timeseries_csv(out / "timeseries.csv")).as_dict()
    assert all(abs(again[k] - doc["criteria"][k]) <= 1e-9 * max(1.0, abs(again[k])) for k in CRITERIA_KEYS)
    assert doc["limits"] == "medium" and 0.0 <= doc["score"]["points"] <= 3.0


def test_evaluate_one_row_per_pulse(tmp_path):
    out = tmp_path / "eval.csv"
    res = CliRunner().invoke(cli, ["evaluate", "--seat", "passive", "--pulses", "SN16,TR24", "--out", str(out)])
    assert res.exit_code == 0, res.output
    rows = list(csv.DictReader(out.open()))
    assert [r["name"] for r in rows] == ["SN16", "TR24"] and [r["pulse"] for r in rows] == ["10", "12"]
    assert [r["limits"] for r in rows] == ["medium", "high"]
    assert set(CRITERIA_COLUMNS.values()) <= set(rows[0])  # the criteria, with units


def test_evaluate_compare_draws_the_box_plot(tmp_path):
    out = tmp_path / "cmp.csv"
    res = CliRunner().invoke(cli, ["evaluate", "--compare", "--pulses", "SN16,TR24", "--out", str(out)])
    assert res.exit_code == 0, res.output
    rows = list(csv.DictReader(out.open()))
    assert sorted({r["seat"] for r in rows}) == ["passive", "semiactive"] and len(rows) == 4
    assert out.with_suffix(".png").stat().st_size > 0


def test_bad_parameter_file_is_a_clean_error_naming_the_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('"seat.kelvin.k" = -1.0\n')
    res = CliRunner().invoke(cli, ["simulate", "--pulse", "SN16", "--params", str(bad), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "seat.kelvin.k" in res.output and "bad.toml" in res.output
    assert not (tmp_path / "o" / "timeseries.csv").exists()
    wrong_seat = tmp_path / "semi.toml"
    wrong_seat.write_text('"control.Kp" = 100.0\n')
    res = CliRunner().invoke(cli, ["simulate", "--seat", "passive", "--pulse", "SN16", "--params", str(wrong_seat),
                                   "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "control.Kp" in res.output


def test_unknown_pulse_and_missing_pulse_are_usage_errors(tmp_path):
    res = CliRunner().invoke(cli, ["simulate", "--pulse", "SN99", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "SN99" in res.output
    res = CliRunner().invoke(cli, ["simulate", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "--pulse" in res.output


def test_controller_option_and_compare_over_seat_controller_pairs(tmp_path):
    out = tmp_path / "pairs.csv"
    res = CliRunner().invoke(cli, ["evaluate", "--compare", "--variants", "passive,semiactive:onoff,semiactive:skyhook",
                                   "--pulses", "SN16", "--out", str(out)])
    assert res.exit_code == 0, res.output
    rows = list(csv.DictReader(out.open()))
    assert [r["seat"] for r in rows] == ["passive", "semiactive:onoff", "semiactive:skyhook"]
    assert out.with_suffix(".png").stat().st_size > 0
    # the onoff seat holds the damper at 9 V through the slide: the shortest stroke of the three
    stroke = {r["seat"]: float(r["xsp_max_cm"]) for r in rows}
    assert stroke["semiactive:onoff"] < stroke["passive"] < stroke["semiactive:skyhook"]
    res = CliRunner().invoke(cli, ["evaluate", "--seat", "passive", "--controller", "onoff", "--pulses", "SN16",
                                   "--out", str(out)])
    assert res.exit_code == 2 and "passive seat has no controller" in res.output
    res = CliRunner().invoke(cli, ["simulate", "--seat", "semiactive", "--controller", "pid", "--pulse", "SN16",
                                   "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "'pid'" in res.output and "skyhook" in res.output
    sky = tmp_path / "sky.toml"
    sky.write_text('"control.Kv" = 300.0\n')
    res = CliRunner().invoke(cli, ["simulate", "--seat", "semiactive", "--controller", "skyhook", "--pulse", "SN16",
                                   "--params", str(sky), "--no-figures", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "control.Kv" in res.output and "paper controller" in res.output
    sky.write_text('"control.c_sky" = 500.0\n')
    res = CliRunner().invoke(cli, ["simulate", "--seat", "semiactive", "--controller", "skyhook", "--pulse", "SN16",
                                   "--params", str(sky), "--no-figures", "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "o" / "criteria.json").read_text())["controller"] == "skyhook"


def test_simulate_scores_with_the_protocol_asked_for(tmp_path):
    out = tmp_path / "p26"
    res = CliRunner().invoke(cli, ["simulate", "--seat", "passive", "--pulse", "TR24", "--protocol", "euroncap2026",
                                   "--out", str(out), "--no-figures"])
    assert res.exit_code == 0, res.output
    doc = json.loads((out / "criteria.json").read_text())
    assert doc["score"]["max_points"] == 1.5 and "/ 1.5 [high]" in res.output  # 0.5 x NIC, Fx+, Fz (2026)


def test_simulate_windows_record_matches_criteria_over_the_record(tmp_path):
    from seattune.criteria.whiplash import OUR_WINDOW_CRITERIA, chosen_windows

    out = tmp_path / "sim"
    res = CliRunner().invoke(cli, ["simulate", "--seat", "passive", "--pulse", "SN16", "--out", str(out),
                                   "--no-figures", "--windows", "record"])
    assert res.exit_code == 0, res.output
    doc = json.loads((out / "criteria.json").read_text())
    ts = read_timeseries_csv(out / "timeseries.csv")
    whole = {k: "record" for k in OUR_WINDOW_CRITERIA}
    again = compute_criteria(ts, windows={**chosen_windows("protocol"), **whole}).as_dict()
    assert doc["windows"] == "record"
    assert all(abs(again[k] - doc["criteria"][k]) <= 1e-9 * max(1.0, abs(again[k])) for k in CRITERIA_KEYS)
    assert doc["criteria"]["Fsh_pos"] > compute_criteria(ts).Fsh_pos  # the window matters here
