"""Clean errors (issue #12, section 3): a blown-up simulation, bad --step, a study file that
validates and then crashes, non-finite options, files with a byte-order mark, file-system
errors. Each is a one-line error with exit status 2 naming the file, key or option."""

from __future__ import annotations

import csv
import json
import logging
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from conftest import error_line as _error_line, small_study_text
from seattune.cli import cli
from seattune.errors import Fault, InputError, SimulationError
from seattune.model.parameters import read_parameter_values
from seattune.optimize.api import OptionValueError
from seattune.optimize.study import load_study

SEATTUNE = str(Path(sys.executable).with_name("seattune"))




# ------------------------------------------------------------------ blown-up simulations
def test_blown_up_simulation_names_the_pulse_and_the_likely_parameter(tmp_path):
    # C1's inertia at its admissible minimum (1e-6 kg m^2, 250x below the default) makes the
    # neck stiffer than the 0.1 ms step can follow: the state is non-finite near 0.1 s
    params = tmp_path / "c1.toml"
    params.write_text('"occupant.C1.inertia" = 1e-6\n"occupant.head.mass" = 4.5\n')
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["simulate", "--seat", "passive", "--pulse", "TR24", "--params", str(params),
                                   "--out", str(out), "--no-figures"])
    line = _error_line(res)
    assert "pulse TR24" in line and "non-finite" in line and "likely" in line
    # the far-from-default parameter comes first, the nearly-default one after it
    assert line.index("occupant.C1.inertia = 1e-06") < line.index("occupant.head.mass = 4.5")
    assert not out.exists()


def test_a_step_that_blows_up_is_named_as_the_likely_cause(tr24):
    from seattune.simulation.simulator import SimulationError, SimulationOptions, Simulator

    # every step above 1e-4 s blows up on the default model: --step refuses them, and the
    # library's error names the step
    res = CliRunner().invoke(cli, ["simulate", "--pulse", "TR24", "--step", "1e-3", "--out", "unused"])
    assert "--step" in _error_line(res) and "1e-06<=x<=0.0001" in _error_line(res)
    with pytest.raises(SimulationError) as err:
        Simulator.for_seat("passive", options=SimulationOptions(step_s=1e-3, control_period_s=1e-3)).run(tr24)
    assert str(err.value).startswith("pulse TR24: the simulation blew up")
    assert "likely cause: the step 0.001 s (default 0.0001 s; try a smaller --step)" in str(err.value)


def test_likely_causes_rank_by_distance_from_default_relative_to_the_range():
    from seattune.model.system import model_parameters
    from seattune.model.parameters import ParameterSet
    from seattune.simulation.simulator import SimulationOptions, likely_causes

    decl = model_parameters("semiactive")
    # decades from the default over the range's decades: C1 inertia log10(2.5e-4/1e-6)/7 = 0.34;
    # head mass log10(5/4.3)/4 = 0.016; Kv linearly (300-250)/1e5 = 0.0005
    pset = ParameterSet(decl, {"control.Kv": 300.0, "occupant.head.mass": 5.0, "occupant.C1.inertia": 1e-6})
    text = likely_causes(pset, SimulationOptions(), n=3)
    assert text.index("occupant.C1.inertia") < text.index("occupant.head.mass") < text.index("control.Kv")
    assert likely_causes(pset, SimulationOptions(), n=1).count(" = ") == 1
    stepped = likely_causes(ParameterSet(decl), SimulationOptions(step_s=5e-4, control_period_s=1e-3))
    assert stepped.startswith("likely cause: the step 0.0005 s")


def test_step_that_does_not_divide_the_control_period_is_refused(tmp_path):
    res = CliRunner().invoke(cli, ["simulate", "--pulse", "SN16", "--step", "3e-5", "--out", str(tmp_path / "o")])
    line = _error_line(res)
    assert "--step" in line and "does not divide the control period 0.0001 s" in line
    assert "2.5e-05 or 3.333e-05" in line  # 0.1 ms / 4 and 0.1 ms / 3, the nearest divisors
    res = CliRunner().invoke(cli, ["simulate", "--pulse", "SN16", "--step", "2.5e-5", "--duration", "0.05",
                                   "--no-figures", "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output


def test_evaluate_where_every_pulse_failed_exits_2_and_keeps_the_rows(tmp_path):
    params = tmp_path / "c1.toml"
    params.write_text('"occupant.C1.inertia" = 1e-6\n')
    out = tmp_path / "e.csv"
    res = CliRunner().invoke(cli, ["evaluate", "--seat", "passive", "--pulses", "SN16,TR24", "--params", str(params),
                                   "--out", str(out)])
    line = _error_line(res)
    assert "c1.toml" in line and "every pulse failed" in line and "occupant.C1.inertia" in line
    rows = list(csv.DictReader(out.open()))
    assert [r["name"] for r in rows] == ["SN16", "TR24"] and all("non-finite" in r["error"] for r in rows)


# ------------------------------------------------------------------ non-finite and negative options
@pytest.fixture(scope="module")
def timeseries(tmp_path_factory):
    out = tmp_path_factory.mktemp("ts")
    res = CliRunner().invoke(cli, ["simulate", "--pulse", "SN16", "--out", str(out), "--no-figures"])
    assert res.exit_code == 0, res.output
    return out / "timeseries.csv"


@pytest.mark.parametrize("args, option", [
    (["criteria", "{ts}", "--contact-threshold", "-1"], "--contact-threshold"),
    (["criteria", "{ts}", "--contact-threshold", "nan"], "--contact-threshold"),
    (["simulate", "--pulse", "SN16", "--duration", "nan", "--out", "{tmp}/o"], "--duration"),
    (["simulate", "--pulse", "SN16", "--step", "nan", "--out", "{tmp}/o"], "--step"),
    (["tune", "{study}", "--timeout", "nan", "--results", "{tmp}"], "--timeout"),
    (["tune", "{study}", "--timeout", "inf", "--results", "{tmp}"], "--timeout"),
])
def test_nan_and_negative_option_values_are_refused(tmp_path, timeseries, args, option):
    study = tmp_path / "s.toml"
    study.write_text(small_study_text("s", 1))
    argv = [a.format(ts=timeseries, tmp=tmp_path, study=study) for a in args]
    line = _error_line(CliRunner().invoke(cli, argv))
    assert option in line
    assert not (tmp_path / "s").exists()  # no study was started


# ------------------------------------------------------------------ study files
@pytest.mark.parametrize("edit, fragment", [
    (lambda s: s.replace("seed = 3", "seed = -1"), "study.seed: -1"),
    (lambda s: s.replace("seed = 3", "seed = 4294967296"), "study.seed: 4294967296"),
    (lambda s: s.replace('name = "random"', 'name = "tpe"\nn_startup_trails = 5'), "method.n_startup_trails"),
    (lambda s: s.replace('name = "random"', 'name = "random"\nn_startup_trials = 5'), "takes no options"),
    (lambda s: s.replace('name = "random"', 'name = "tpe"\nn_startup_trials = "ten"'), "method.n_startup_trials"),
    (lambda s: s.replace('name = "random"', 'name = "tpe"\nn_startup_trials = -3'), "expected >= 0"),
    (lambda s: s.replace('name = "random"', 'name = "tpe"\ngamma = 3'), "method.gamma"),
    (lambda s: s.replace('name = "random"', 'name = "tpe"\nseed = 1'), "study.seed"),
    (lambda s: s.replace('name = "random"', 'name = "nsga2"\ncrossover_prob = 1.5'), "method.crossover_prob"),
    (lambda s: s.replace('name = "random"', 'name = "qmc"\nqmc_type = "lattice"'), "method.qmc_type"),
    (lambda s: s + "\n[constraints]\nmax_seatpan_stroke_cm = nan\n", "constraints.max_seatpan_stroke_cm: nan"),
    (lambda s: s + "\n[constraints]\nmax_seatback_rotation_deg = inf\n", "constraints.max_seatback_rotation_deg"),
    (lambda s: s.replace("log = true", 'kind = "int"').replace("lower = 100.0", "lower = 100.2")
     .replace("upper = 400.0", "upper = 100.8"), "hold no integer"),
    (lambda s: s.replace('kind = "score"', 'kind = "capping_percent"\ncriteria = { NICE = 1.0 }'),
     "objectives[0].criteria.NICE"),
    (lambda s: s.replace('kind = "score"', 'kind = "capping_percent"\ncriteria = { NIC = 0.0 }'), "every weight is 0"),
    (lambda s: s.replace('kind = "score"', 'kind = "score"\ncriteria = { NIC = 1.0 }'), "objectives[0].criteria"),
])
def test_study_files_that_used_to_crash_later_name_the_key(tmp_path, edit, fragment):
    f = tmp_path / "bad.toml"
    f.write_text(edit(small_study_text("bad", 3)))
    with pytest.raises(InputError) as err:
        load_study(f)
    assert fragment in str(err.value) and "bad.toml" in str(err.value)


def test_valid_method_options_and_integer_bounds_are_kept(tmp_path):
    text = (small_study_text("ok", 3).replace('name = "random"', 'name = "tpe"\nn_startup_trials = 4\nconstant_liar = false')
            .replace("log = true", 'kind = "int"').replace("lower = 100.0", "lower = 100.5"))
    f = tmp_path / "ok.toml"
    f.write_text(text.replace('kind = "score"', 'kind = "capping_percent"\ncriteria = { NIC = 1.0, Nkm = 2 }'))
    d = load_study(f)
    assert d.method_options == {"n_startup_trials": 4, "constant_liar": False}
    assert (d.variables[0].lower, d.variables[0].upper) == (101.0, 400.0)  # the integers in [100.5, 400]
    assert dict(d.objectives[0].criteria) == {"NIC": 1.0, "Nkm": 2}


def test_a_constraint_no_design_can_meet_is_warned_about(tmp_path, caplog):
    f = tmp_path / "neg.toml"
    f.write_text(small_study_text("neg", 3) + "\n[constraints]\nmax_seatpan_stroke_cm = -1.0\n")
    with caplog.at_level(logging.WARNING, logger="seattune.optimize.study"):
        d = load_study(f)
    assert d.constraints.max_seatpan_stroke_cm == -1.0
    assert any("max_seatpan_stroke_cm" in r.message and "no design can meet it" in r.message for r in caplog.records)


# ------------------------------------------------------------------ byte-order marks
def test_study_parameter_and_pulse_set_files_with_a_bom_are_read(tmp_path):
    study = tmp_path / "bom.toml"
    text = small_study_text("bom", 3)
    study.write_bytes(b"\xef\xbb\xbf" + text.encode())
    assert load_study(study).name == "bom" and load_study(study).variables[0].name == "control.Kv"
    toml_params = tmp_path / "p.toml"
    toml_params.write_bytes(b"\xef\xbb\xbf" + b'"control.Kv" = 300.0\n')
    json_params = tmp_path / "p.json"
    json_params.write_bytes(b"\xef\xbb\xbf" + json.dumps({"control.Kv": 300.0}).encode())
    assert read_parameter_values(toml_params) == read_parameter_values(json_params) == {"control.Kv": 300.0}
    pulse_set = tmp_path / "set.toml"
    pulse_set.write_bytes(b"\xef\xbb\xbf" + b'[[pulse]]\nname = "SN16"\n')
    from seattune.pulses.io import resolve_pulses

    assert [p.name for p in resolve_pulses(str(pulse_set))] == ["SN16"]


def test_a_parameter_file_that_is_not_utf8_is_a_clean_error(tmp_path):
    bad = tmp_path / "latin1.toml"
    bad.write_bytes('"control.Kv" = 300.0 # r\xe9glage\n'.encode("latin-1"))
    with pytest.raises(InputError, match="latin1.toml: not a UTF-8 text file"):
        read_parameter_values(bad)


# ------------------------------------------------------------------ file-system errors
def test_storage_that_is_a_folder_or_in_a_missing_folder_is_refused(tmp_path):
    study = tmp_path / "s.toml"
    study.write_text(small_study_text("s", 1))
    (tmp_path / "adir").mkdir()
    for command in ("tune", "status"):
        line = _error_line(CliRunner().invoke(cli, [command, str(study), "--storage", str(tmp_path / "adir")]))
        assert "--storage" in line and "is a folder" in line
    missing = tmp_path / "nowhere" / "journal.log"  # a typo in the folder: refused, nothing created
    line = _error_line(CliRunner().invoke(cli, ["tune", str(study), "--storage", str(missing)]))
    assert "--storage" in line and "does not exist" in line
    for argv in (["status", str(study)], ["export", str(study), "--out", str(tmp_path / "x.toml")]):
        line = _error_line(CliRunner().invoke(cli, [*argv, "--storage", str(missing)]))
        assert "--storage" in line and "no such journal file" in line and "does not exist" in line
    assert not missing.parent.exists()


def _can(cmd: list[str]) -> bool:
    return shutil.which(cmd[0]) is not None and subprocess.run(cmd, capture_output=True).returncode == 0


@pytest.mark.skipif(not _can(["unshare", "--mount", "true"]),
                    reason="needs a private mount namespace (unshare --mount: root with CAP_SYS_ADMIN) to mount "
                           "a real read-only file system; root ignores file permissions")
def test_a_read_only_output_folder_is_a_one_line_error(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    script = (f"mount -t tmpfs -o ro none {ro} || exit 99; "
              f"{SEATTUNE} pulses export --pulses SN16 --out {ro}/pulses; echo rc=$?; "
              f"{SEATTUNE} evaluate --pulses SN16 --out {ro}/e.csv; echo rc=$?")
    res = subprocess.run(["unshare", "--mount", "--propagation", "private", "sh", "-c", script],
                         capture_output=True, text=True, timeout=120)
    if res.returncode == 99:
        pytest.skip(f"cannot mount a read-only tmpfs here: {res.stderr.strip()}")
    assert res.stdout.count("rc=2") == 2, res.stdout + res.stderr
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("Error:")]
    assert len(errors) == 2 and all("Read-only file system" in e and str(ro) in e for e in errors), res.stderr
    assert "Traceback" not in res.stderr


_NO_DAC = ["setpriv", "--bounding-set=-dac_override,-dac_read_search"]
"""Run a command as root without the capabilities that let root ignore file permissions."""


@pytest.mark.skipif(not _can([*_NO_DAC, "true"]),
                    reason="needs setpriv and the right to drop CAP_DAC_OVERRIDE (root reads any file, so a "
                           "mode-000 file is unreadable only without that capability)")
def test_an_unreadable_file_in_a_pulse_folder_is_a_one_line_error(tmp_path):
    res = CliRunner().invoke(cli, ["pulses", "export", "--pulses", "SN16,TR24", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    (tmp_path / "TR24.csv").chmod(0o000)
    try:
        res = subprocess.run([*_NO_DAC, SEATTUNE, "pulses", "list", "--pulses", str(tmp_path)],
                             capture_output=True, text=True, timeout=120)
    finally:
        (tmp_path / "TR24.csv").chmod(0o644)
    assert res.returncode == 2, res.stdout + res.stderr
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("Error:")]
    assert len(errors) == 1 and "TR24.csv" in errors[0] and "Permission denied" in errors[0], res.stderr
    assert "Traceback" not in res.stderr


# ------------------------------------------------------------------ errors raised in workers
@pytest.mark.parametrize("error", [
    InputError("study.toml:3", "value 60.0 - outside the admissible range [0.05, 50.0]"),
    Fault("results/x", "stopped by SIGTERM"),
    OptionValueError("--backend", "'dask' needs --scheduler"),
    SimulationError("SN16: non-finite state at 12.3 ms"),
])
def test_errors_survive_pickling_as_a_worker_hands_them_back(error):
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is type(error) and str(back) == str(error)
    assert getattr(back, "where", None) == getattr(error, "where", None)


def test_a_parameter_out_of_range_in_worker_processes_is_the_one_line_error():
    """Two worker processes: the error raised in one reaches the caller as itself, not as
    joblib's "a result has failed to un-serialize"."""
    from seattune.pulses import resolve_pulses
    from seattune.simulation.batch import evaluate_pulses

    with pytest.raises(InputError, match=r"occupant\.neck\.k_scale.*60.*\[0\.05, 50\.0\]"):
        evaluate_pulses("passive", {"occupant.neck.k_scale": 60.0}, resolve_pulses("SN16,TR24"), n_jobs=2)


def test_a_loaded_packaged_protocol_reaches_worker_processes_from_any_directory(tmp_path, monkeypatch):
    """evaluate_pulses(protocol=<Protocol>, n_jobs=2) outside the repository: the workers used to
    reload it from its display path (seattune/scoring/limits/...) and failed with "not found"
    (seattune sensitivity --n-jobs 2 run from another directory)."""
    from seattune.pulses import resolve_pulses
    from seattune.scoring.euroncap import load_protocol
    from seattune.simulation.batch import evaluate_pulses

    monkeypatch.chdir(tmp_path)
    protocol = load_protocol("kaya2024")
    pulses = resolve_pulses("SN16,TR24")
    two = evaluate_pulses("passive", {}, pulses, protocol=protocol, n_jobs=2)
    one = evaluate_pulses("passive", {}, pulses, protocol=protocol, n_jobs=1)
    assert [ev.score["points"] for ev in two] == [ev.score["points"] for ev in one]
    assert [ev.criteria["NIC"] for ev in two] == [ev.criteria["NIC"] for ev in one]


@pytest.mark.parametrize("args", [
    ["mechanisms", "--pulses", "SN16", "--out"],
    ["simulate", "--pulse", "SN16", "--out"],
    ["pulses", "export", "--out"],
    ["tune", "studies/quickstart.toml", "--results"],
    ["calibrate", "studies/calibration.toml", "--results"],
])
def test_an_output_folder_inside_a_file_is_refused_before_anything_runs(tmp_path, args):
    """Every command's output folder goes through one check (cli._common.check_output_dir)."""
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    r = CliRunner().invoke(cli, [*args, str(blocker / "sub")])
    assert r.exit_code == 2 and "not a folder" in r.output and "Traceback" not in r.output, r.output
