"""Output paths and clean input errors (issue 20, sections 1 and 2): devices, FIFOs and links as
outputs; bounded readers; one-line errors where there were tracebacks or silent results;
admissible ranges; messages that name the right row, column or file."""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
import tempfile
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import error_line as _error_line, small_study_text
from seattune import _io
from seattune.cli import cli
from seattune.criteria import REQUIRED_CHANNELS, TimeSeries, write_timeseries_csv
from seattune.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
FAULTS = STUDIES / "faults" / "prototype.toml"




T = np.round(np.arange(-100, 2001) * 1e-4, 12)  # -10 ms .. 200 ms at 10 kHz


def _series(**over) -> dict[str, np.ndarray]:
    """All required channels zero except a head-restraint contact of 150 N from 50 to 80 ms."""
    d = {name: np.zeros(T.size) for name in REQUIRED_CHANNELS}
    d["time_s"] = T.copy()
    d["hr_force_n"] = np.where((T >= 0.05 - 1e-9) & (T <= 0.08 + 1e-9), 150.0, 0.0)
    d.update(over)
    return d


def _ts_csv(path: Path, **over) -> Path:
    write_timeseries_csv(path, TimeSeries(_series(**over)))
    return path


# ================================================================== 1. output paths
def test_an_output_path_that_is_a_fifo_is_refused_and_the_fifo_kept(tmp_path):
    fifo = tmp_path / "out.json"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match=r"out\.json: is a FIFO \(named pipe\); expected a regular file"):
        _io.write_json(fifo, {"a": 1})
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)  # not replaced by a plain file
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]  # no temporary file left


def test_a_command_refuses_a_fifo_output_before_it_simulates(tmp_path):
    fifo = tmp_path / "rows.csv"
    os.mkfifo(fifo)
    res = CliRunner().invoke(cli, ["evaluate", "--pulses", "SN16", "--out", str(fifo)])
    line = _error_line(res)
    assert "'--out'" in line and "is a FIFO" in line and "rows.csv" in line
    assert "SN16" not in res.output.replace(line, "")  # no pulse was evaluated
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


def test_output_to_dev_null_is_refused_before_anything_is_written(tmp_path, monkeypatch):
    # whatever the code does, nothing may be created or renamed in /dev: both are made to fail
    def forbidden(*args, **kwargs):
        raise AssertionError(f"a write was attempted: {args}")

    monkeypatch.setattr(tempfile, "mkstemp", forbidden)
    monkeypatch.setattr(os, "replace", forbidden)
    before = os.stat("/dev/null")
    with pytest.raises(InputError, match="/dev/null: is a character device; expected a regular file"):
        _io.write_text("/dev/null", "x\n")
    monkeypatch.undo()
    csv_path = _ts_csv(tmp_path / "ts.csv")  # written unpatched
    monkeypatch.setattr(tempfile, "mkstemp", forbidden)
    monkeypatch.setattr(os, "replace", forbidden)
    res = CliRunner().invoke(cli, ["criteria", str(csv_path), "-o", "/dev/null"])
    line = _error_line(res)
    assert "'-o' / '--output'" in line and "/dev/null" in line and "character device" in line
    after = os.stat("/dev/null")
    assert stat.S_ISCHR(after.st_mode) and after.st_ino == before.st_ino


def test_output_through_a_symlink_replaces_its_target_and_keeps_the_link(tmp_path):
    target = tmp_path / "runs" / "run3.csv"
    target.parent.mkdir()
    target.write_text("old\n")
    link = tmp_path / "latest.csv"
    link.symlink_to(Path("runs") / "run3.csv")  # relative, as users make them
    _io.write_csv(link, ["a"], [[1]])
    assert link.is_symlink() and os.readlink(link) == str(Path("runs") / "run3.csv")
    assert target.read_text() == "a\n1\n"
    assert sorted(p.name for p in target.parent.iterdir()) == ["run3.csv"]  # temporary file removed
    # a dangling link: the file it names is created, as a plain open would
    dangling = tmp_path / "next.csv"
    dangling.symlink_to(tmp_path / "runs" / "run4.csv")
    _io.write_text(dangling, "new\n")
    assert dangling.is_symlink() and (tmp_path / "runs" / "run4.csv").read_text() == "new\n"


def test_a_symlink_to_a_fifo_is_refused_like_the_fifo(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    link = tmp_path / "out.csv"
    link.symlink_to(fifo)
    with pytest.raises(InputError, match=r"out\.csv: is a FIFO \(named pipe\) \(the link's target .*pipe\)"):
        _io.write_text(link, "x\n")
    assert link.is_symlink() and stat.S_ISFIFO(os.stat(link).st_mode)


def test_an_output_folder_that_is_a_symlink_to_a_folder_is_an_ordinary_folder(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "out").symlink_to(real, target_is_directory=True)
    res = CliRunner().invoke(cli, ["pulses", "export", "--pulses", "SN16", "--out", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "out").is_symlink() and [p.name for p in real.iterdir()] == ["SN16.csv"]


# ================================================================== 2. bounded readers
_READERS = textwrap.dedent("""
    import resource, sys
    resource.setrlimit(resource.RLIMIT_AS, (1_500_000_000, 1_500_000_000))  # an unbounded read fails fast
    from pathlib import Path
    from seattune.errors import InputError
    from seattune.pulses.io import read_pulse_csv, resolve_pulses
    from seattune.criteria.schema import read_timeseries_csv
    from seattune.criteria.isomme import read_channel
    from seattune.model.parameters import read_parameter_values
    from seattune.optimize.study import load_study
    from seattune.optimize.calibration import load_calibration_study, read_table_a2
    from seattune.model.faults import load_fault_set
    from seattune.scoring.euroncap import load_protocol
    readers = [read_pulse_csv, resolve_pulses, read_timeseries_csv, read_channel, read_parameter_values,
               load_study, load_calibration_study, read_table_a2, load_fault_set, load_protocol]
    for path in sys.argv[1:]:
        for reader in readers:
            try:
                reader(Path(path) if reader is read_channel else path)
                print(reader.__name__, "READ IT")
            except InputError as exc:
                print(reader.__name__, exc)
""")


def test_every_reader_refuses_dev_zero_and_a_fifo_without_reading_them(tmp_path):
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)  # opening it would block until a writer comes: it must not be opened
    res = subprocess.run([sys.executable, "-c", _READERS, "/dev/zero", str(fifo)], capture_output=True,
                         text=True, timeout=300, cwd=tmp_path)
    assert res.returncode == 0 and "Traceback" not in res.stderr, res.stderr[-2000:]
    lines = res.stdout.splitlines()
    assert len(lines) == 20, res.stdout
    for line in lines[:10]:
        assert "/dev/zero: is a character device; expected the " in line and "as a regular file" in line, line
    for line in lines[10:]:
        assert f"{fifo}: is a FIFO (named pipe)" in line, line


def test_a_file_above_the_size_limit_is_refused_with_its_name_size_and_the_limit(tmp_path, monkeypatch):
    from seattune import _input

    big = tmp_path / "big.csv"
    with open(big, "wb") as fh:  # sparse: 200 MB + 1 byte on no disk
        fh.truncate(_input.MAX_INPUT_BYTES + 1)
    with pytest.raises(InputError) as err:
        _input.read_bytes(big, "pulse CSV file")
    assert str(err.value) == (f"{big}: 200000001 bytes; expected a pulse CSV file of at most 200000000 bytes "
                              "(200 MB)")
    # every reader goes through it: with the limit lowered, a small file is refused by each
    monkeypatch.setattr(_input, "MAX_INPUT_BYTES", 100)
    small = tmp_path / "p.toml"
    small.write_text('"control.Kv" = 300.0\n' * 10)  # 210 bytes
    from seattune.model.parameters import read_parameter_values
    from seattune.pulses.io import read_pulse_csv

    for reader in (read_parameter_values, read_pulse_csv):
        with pytest.raises(InputError, match=r"p\.toml: 210 bytes; expected a .* of at most 100 bytes"):
            reader(small)


# ================================================================== 2. tracebacks -> one line
@pytest.mark.parametrize("raw, bad, line_no", [(b"time_s,head_ax_m_s2\n\xff\xfe\x00\x01,1\n", b"\xff", 2),
                                              ("# Kraft in N, gemessen an der Kopfst\u00fctze\ntime_s,hr_force_n\n"
                                               .encode("latin-1"), b"\xfc", 1)])
def test_criteria_on_a_binary_or_latin1_csv_names_the_byte(tmp_path, raw, bad, line_no):
    path = tmp_path / "t.csv"
    path.write_bytes(raw)
    line = _error_line(CliRunner().invoke(cli, ["criteria", str(path)]))
    assert f"t.csv: not a UTF-8 text file (not UTF-8 text at byte {raw.index(bad)}, line {line_no}: " in line
    assert "expected the time-series CSV file saved as UTF-8" in line


def _calibration(tmp_path, edit=lambda s: s, table=None) -> Path:
    """A copy of the shipped calibration study (and its reference tables) with ``edit`` applied."""
    shutil.copytree(STUDIES / "reference", tmp_path / "reference")
    if table is not None:
        table(tmp_path / "reference" / "table_a2_passive.csv")
    study = tmp_path / "cal.toml"
    study.write_text(edit((STUDIES / "calibration.toml").read_text()))
    return study


@pytest.mark.parametrize("edit, table, fragment", [
    (lambda s: s.replace("target_ms = 50.0", "target_ms = -5.0"), None,
     "cal.toml: targets.release.target_ms: -5.0: expected a release time in ms > 0"),
    (lambda s: s.replace("NIC = 1.0,", "NIC = nan,"), None,
     "cal.toml: targets.weights.NIC: nan: expected a finite number >= 0"),
    (lambda s: s.replace("Nkm = 1.0,", "Nkn = 1.0,"), None,
     "cal.toml: targets.weights.Nkn: 'Nkn' is not a column of"),
    (lambda s: s, lambda p: p.write_text(p.read_text().replace("2,TR16,8.19,", "2,TR16,8.19x,")),
     "table_a2_passive.csv:3, column 'NIC': '8.19x' is not a number; expected the paper's NIC of pulse TR16"),
])
def test_calibration_inputs_are_checked_when_the_study_is_loaded(tmp_path, edit, table, fragment):
    # loaded, not run: the old code accepted these and a calibration of hours would start
    from seattune.optimize.calibration import load_calibration_study

    study = _calibration(tmp_path, edit, table)
    with pytest.raises(InputError) as err:
        load_calibration_study(study)
    assert fragment in str(err.value), str(err.value)


def test_calibrate_with_binary_bytes_in_the_study_is_a_one_line_error(tmp_path):
    study = _calibration(tmp_path)
    raw = study.read_bytes().replace(b'name = "calibration"', b'name = "cal\x00\xff\xfe"')
    study.write_bytes(raw)
    results = tmp_path / "results"
    line = _error_line(CliRunner().invoke(cli, ["calibrate", str(study), "--results", str(results)]))
    at = raw.index(bytes([0xff]))
    assert f"cal.toml: not a UTF-8 text file (not UTF-8 text at byte {at}, line" in line
    assert not results.exists()  # refused before the results folder is made


def test_a_study_nested_too_deep_is_a_one_line_error(tmp_path):
    from seattune.optimize.study import load_study

    base = small_study_text("deep", 2)
    assert "[pulses]\n" in base
    for depth, fragment in [(5000, "nested too deep for the parser; expected at most 32 levels"),
                            (40, "key pulses.x[0][0][0]"), (40, "nested more than 32 deep; expected at most 32")]:
        path = tmp_path / f"d{depth}.toml"
        path.write_text(base.replace("[pulses]\n", "[pulses]\nx = " + "[" * depth + "1" + "]" * depth + "\n", 1))
        with pytest.raises(InputError) as err:
            load_study(path)
        assert str(err.value).startswith(f"{path}: ") and fragment in str(err.value), str(err.value)
    line = _error_line(CliRunner().invoke(cli, ["tune", str(tmp_path / "d5000.toml"), "--results",
                                                str(tmp_path / "results")]))
    assert "d5000.toml: tables and arrays nested too deep" in line


# ================================================================== 2. silent -> error
def test_duplicate_keys_in_a_parameter_file_are_refused(tmp_path):
    from seattune.model.parameters import read_parameter_values

    path = tmp_path / "p.json"
    path.write_text('{"control.Kv": 300.0, "control.Ka": 0.3, "control.Kv": 400.0}')
    with pytest.raises(InputError, match=r"p\.json: key 'control\.Kv' appears twice in one object "
                                         r"\(values 300\.0 and 400\.0\); expected each key once"):
        read_parameter_values(path)
    nested = tmp_path / "n.json"
    nested.write_text('{"control": {"Kv": 300.0}, "control.Kv": 400.0}')
    with pytest.raises(InputError, match=r"n\.json: control\.Kv: given twice"):
        read_parameter_values(nested)
    toml = tmp_path / "p.toml"
    toml.write_text('"control.Kv" = 300.0\n[control]\nKv = 400.0\n')
    with pytest.raises(InputError, match=r"p\.toml: control\.Kv: given twice"):
        read_parameter_values(toml)


def test_a_scenario_given_twice_is_refused(tmp_path):
    res = CliRunner().invoke(cli, ["evaluate", "--seat", "semiactive", "--pulses", "SN16", "--faults", str(FAULTS),
                                   "--scenario", "nominal,nominal", "--out", str(tmp_path / "f.csv")])
    line = _error_line(res)
    assert "--scenario" in line and "'nominal' is listed twice" in line
    assert not (tmp_path / "f.csv").exists()


def test_faults_on_the_passive_seat_are_refused(tmp_path):
    res = CliRunner().invoke(cli, ["evaluate", "--seat", "passive", "--pulses", "SN16", "--faults", str(FAULTS),
                                   "--out", str(tmp_path / "f.csv")])
    line = _error_line(res)
    assert "--faults: --seat passive" in line and "expected --seat semiactive" in line
    assert not (tmp_path / "f.csv").exists()


def test_a_non_physical_head_restraint_force_is_refused_naming_column_line_and_value(tmp_path):
    from seattune.criteria import compute_criteria, read_timeseries_csv

    good = _ts_csv(tmp_path / "good.csv")
    assert compute_criteria(read_timeseries_csv(good)).HrCt == pytest.approx(50.0)
    hr = _series()["hr_force_n"]
    hr[np.flatnonzero(T >= 0.03 - 1e-9)[0]] = 1e300  # one sample at 30 ms
    path = _ts_csv(tmp_path / "spike.csv", hr_force_n=hr)
    line = 1 + 1 + int(np.flatnonzero(T >= 0.03 - 1e-9)[0])  # header, then one line per sample
    msg = _error_line(CliRunner().invoke(cli, ["criteria", str(path)]))
    assert f"spike.csv:{line}, column 'hr_force_n': 1e+300 N is beyond any physical hr_force_n" in msg
    assert "|value| <= 100000 N" in msg


def test_a_simulated_run_is_inside_the_physical_bounds(tmp_path, tr24):
    from seattune.criteria import read_timeseries_csv
    from seattune.simulation.simulator import Simulator

    for seat in ("passive", "semiactive"):  # TR24: the most severe pulse of the library
        path = tmp_path / f"{seat}.csv"
        write_timeseries_csv(path, Simulator.for_seat(seat).run(tr24).timeseries)
        assert read_timeseries_csv(path)["hr_force_n"].max() > 100.0


def _isomme(tmp_path) -> Path:
    from seattune.criteria.isomme import write_isomme

    write_isomme(tmp_path / "t", TimeSeries(_series()))
    return tmp_path / "t"


def test_isomme_two_files_of_one_channel_code_are_refused(tmp_path):
    from seattune.criteria.isomme import read_isomme

    folder = _isomme(tmp_path)
    files = sorted((folder / "Channel").glob("SEATTUNE.0*"))
    hr = next(p for p in files if "11HERE0000BRFOX0" in p.read_text())
    copy = folder / "Channel" / "SEATTUNE.099"
    copy.write_text(hr.read_text().replace("\n150.0\n", "\n450.0\n"))
    with pytest.raises(InputError) as err:
        read_isomme(folder)
    assert f"channel code 11HERE0000BRFOX0 (hr_force_n) in 2 files ({hr.name}, SEATTUNE.099)" in str(err.value)


def test_isomme_channel_count_that_disagrees_with_the_files_is_warned_about(tmp_path):
    from seattune.criteria.isomme import read_isomme

    folder = _isomme(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read_isomme(folder)  # as written: no warning
    n = len(list((folder / "Channel").glob("SEATTUNE.[0-9][0-9][0-9]")))
    mme = folder / "SEATTUNE.mme"
    assert f"Number of channels          :{n}\n" in mme.read_text()
    mme.write_text(mme.read_text().replace(f":{n}\n", f":{n + 1}\n"))
    res = CliRunner().invoke(cli, ["criteria", str(folder)])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert any(f"SEATTUNE.mme: 'Number of channels' '{n + 1}', but {n} channel file(s)" in w
               for w in out["warnings"]), out["warnings"]


# ================================================================== 2. admissible ranges
def test_a_head_of_10_grams_is_refused_and_every_occupant_default_is_admissible():
    from seattune.model.occupant import load_occupant, occupant_names, parameters
    from seattune.model.parameters import ParameterSet
    from seattune.model.system import model_parameters

    with pytest.raises(InputError, match=r"occupant\.head\.mass: value 0\.01 kg outside the admissible range "
                                         r"\[2\.0, 7\.0\]"):
        ParameterSet(model_parameters("passive"), {"occupant.head.mass": 0.01})
    for name in occupant_names():  # f05 .. m95 inside, with room for a 2 % sensitivity step
        for p in parameters(load_occupant(name)):
            if p.name.endswith((".mass", ".inertia")):
                assert p.lower <= 0.98 * p.default and 1.02 * p.default <= p.upper, (name, p.name)
                assert f"admissible {p.lower:g}-{p.upper:g} " in p.source, p.source
    seat = {p.name: p for p in model_parameters("passive")}
    assert (seat["seat.seatpan.mass"].lower, seat["seat.seatback.mass"].upper) == (2.0, 30.0)


# ================================================================== 2. misleading messages
def test_irregular_sampling_names_the_first_irregular_row(tmp_path):
    from seattune.criteria import read_timeseries_csv

    t = T.copy()
    t[1500:] += 0.01  # one gap of 10 ms at 140 ms (a lost block of samples), the rest regular
    path = tmp_path / "odd.csv"
    d = _series()
    d["time_s"] = t
    header = list(d)
    rows = "\n".join(",".join(repr(float(d[c][i])) for c in header) for i in range(t.size))
    path.write_text(",".join(header) + "\n" + rows + "\n")
    with pytest.raises(InputError) as err:
        read_timeseries_csv(path)
    assert str(err.value).startswith(f"{path}:{1500 + 2}, column 'time_s': step 0.0101")  # header is line 1
    assert "expected a uniform step of 0.0001" in str(err.value)


@pytest.mark.parametrize("header, problem", [
    ("accel_g,time_s", "the columns are in the wrong order"),
    ("time_s,accel_g,accel_m_s2", "both accel_m_s2 and accel_g (one acceleration column only)"),
    ("time_s,time_s", "missing column(s) ['accel_m_s2 or accel_g']; repeated column(s) ['time_s']"),
])
def test_a_pulse_header_problem_says_only_what_applies(tmp_path, header, problem):
    from seattune.pulses.io import read_pulse_csv

    path = tmp_path / "p.csv"
    path.write_text(header + "\n" + "\n".join(f"{i * 1e-4},{1.0}" for i in range(20)) + "\n")
    with pytest.raises(InputError) as err:
        read_pulse_csv(path)
    assert str(err.value) == (f"{path}:1: header {header!r}: {problem}; expected exactly the two columns "
                              "time_s,accel_m_s2 or time_s,accel_g, in this order")
    assert "[]" not in str(err.value)


def test_a_folder_given_as_file_in_a_pulse_set_is_called_a_folder(tmp_path):
    from seattune.pulses.io import read_pulse_set

    (tmp_path / "pulses").mkdir()
    (tmp_path / "set.toml").write_text('[[pulse]]\nfile = "pulses"\n')
    with pytest.raises(InputError) as err:
        read_pulse_set(tmp_path / "set.toml")
    assert str(err.value).startswith(f"{tmp_path / 'set.toml'}: pulse[0].file: 'pulses' is a folder ")
    assert "not found" not in str(err.value)
