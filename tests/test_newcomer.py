"""A newcomer's first commands (issue 20 section 5): the progress bar on a real terminal, a
command piped into ``head``, the committed Pareto fronts re-analysed from their CSVs, labelled
totals, units in CSV columns, and the shipped studies' bounds around the calibrated defaults."""

from __future__ import annotations

import os
import select
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SEATTUNE = str(Path(sys.executable).with_name("seattune"))


# ------------------------------------------------------------------ the progress bar on a terminal
_BAR_SCRIPT = textwrap.dedent("""
    import optuna
    from seattune.optimize._progress import progress_bar
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study()
    study.optimize(lambda t: t.suggest_float("x", 0, 1), n_trials=2)
    bar = progress_bar(study, 4)
    print("bar" if bar is not None else "no bar", flush=True)
    if bar is not None:
        study.optimize(lambda t: t.suggest_float("x", 0, 1), n_trials=1)
        bar.update_from(study)
        bar.close()
""")


def _stderr_on_pty(rows: int, cols: int) -> str:
    """Run the bar script with its standard error on a real pseudo-terminal of ``rows`` x
    ``cols`` (0 x 0 is what os.openpty gives, as under ``script`` with no terminal of its own)."""
    import fcntl
    import struct
    import termios

    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", rows, cols, 0, 0))
    proc = subprocess.Popen([sys.executable, "-c", _BAR_SCRIPT], stdout=subprocess.PIPE, stderr=slave)
    os.close(slave)
    chunks = []
    while True:
        ready, _, _ = select.select([master], [], [], 60)
        if not ready:
            break
        try:
            data = os.read(master, 4096)
        except OSError:  # EIO: the child closed its end
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    out = proc.stdout.read().decode()
    assert proc.wait() == 0
    assert out.strip() == "bar"
    return b"".join(chunks).decode("utf-8", "replace")


@pytest.mark.parametrize("rows, cols", [(0, 0), (24, 80)])
def test_progress_bar_is_drawn_on_a_pseudo_terminal(rows, cols):
    """On a 0 x 0 terminal tqdm computed -1 rows and drew nothing (the bar 'hidden'); now a bar
    with the trial count is drawn on any terminal."""
    text = _stderr_on_pty(rows, cols)
    assert "3/4" in text and "trial" in text and "%|" in text, repr(text)


def test_progress_bar_is_not_drawn_into_a_pipe():
    proc = subprocess.run([sys.executable, "-c", _BAR_SCRIPT], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "no bar"
    assert "trial" not in proc.stderr and "%|" not in proc.stderr


# ------------------------------------------------------------------ output into a closed pipe
def test_output_into_a_closed_pipe_exits_0_without_a_traceback():
    """``seattune pulses list | head -1``: the reader leaves early; the command exits 0 (click
    made it 1) and prints no BrokenPipeError."""
    proc = subprocess.Popen([SEATTUNE, "pulses", "list"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # no reader left: the first write fails with EPIPE
    err = proc.stderr.read().decode()
    assert proc.wait() == 0 and "BrokenPipe" not in err and "Traceback" not in err, err
    shell = subprocess.run(["bash", "-c", f"set -o pipefail; {SEATTUNE} pulses list | head -1"],
                           capture_output=True, text=True, timeout=120)
    assert shell.returncode == 0 and shell.stdout.count("\n") == 1 and "BrokenPipe" not in shell.stderr


def test_pareto_help_shows_percent_signs_once():
    from click.testing import CliRunner

    from seattune.cli import cli

    res = CliRunner().invoke(cli, ["pareto", "--help"])
    assert res.exit_code == 0 and "%%" not in res.output and "100 % of capping" in " ".join(res.output.split())


# ------------------------------------------------------------------ Pareto fronts from their CSVs
def _synthetic_journal(results: Path, name: str, seed: int, shift: float) -> None:
    """A two-objective study of 48 trials (about a third infeasible) in a journal file, as
    ``seattune tune`` keeps it (the objectives' names and each trial's feasibility)."""
    import numpy as np
    import optuna
    from optuna.distributions import FloatDistribution
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    (results / name).mkdir(parents=True)
    storage = JournalStorage(JournalFileBackend(str(results / name / "journal.log")))
    study = optuna.create_study(study_name=name, storage=storage, directions=["minimize", "minimize"])
    study.set_user_attr("objectives", ["weighted_capping_percent", "packaging_seatback_top_cm"])
    rng = np.random.default_rng(seed)
    for _ in range(48):
        x = float(rng.uniform())
        neck = 30.0 + 15.0 * x + float(rng.uniform(0, 3))
        packaging = shift + 20.0 * (1.0 - x) ** 2 + float(rng.uniform(0, 3))
        study.add_trial(optuna.trial.create_trial(
            values=[neck, packaging], params={"x": x}, distributions={"x": FloatDistribution(0.0, 1.0)},
            user_attrs={"feasible": bool(rng.uniform() > 0.3)}))


def test_pareto_from_front_csvs_gives_the_journals_numbers(tmp_path):
    """The comparison, hypervolumes, history and convergence from the front files (and the
    files beside them) are those computed from the journals, to the last digit."""
    import json

    from click.testing import CliRunner

    from seattune.cli import cli

    results = tmp_path / "results"
    _synthetic_journal(results, "base", 1, 18.0)
    _synthetic_journal(results, "cand", 2, 16.0)
    first, again = tmp_path / "from_journals", tmp_path / "from_csv"
    r = CliRunner().invoke(cli, ["pareto", "base", "cand", "--results", str(results), "--out", str(first),
                                 "--generation-size", "8"])
    assert r.exit_code == 0, r.output
    r2 = CliRunner().invoke(cli, ["pareto", str(first / "base_front.csv"), str(first / "cand_front.csv"),
                                  "--out", str(again)])
    assert r2.exit_code == 0, r2.output
    for name in ("front_comparison.csv", "hypervolume_history.csv", "base_front.csv", "cand_front.csv"):
        assert (again / name).read_bytes() == (first / name).read_bytes(), name
    a, b = (json.loads((d / "summary.json").read_text()) for d in (first, again))
    assert b == a and a["comparison"]["at_equal_first"]["levels"] and a["studies"]["base"]["trials"] == 48
    assert a["studies"]["base"]["generations"] == 6  # 48 trials in generations of 8
    assert r2.output.replace(str(again), "OUT") == r.output.replace(str(first), "OUT")


def test_pareto_reanalyses_the_committed_fronts(tmp_path):
    """``seattune pareto`` on results/pareto/with_recliner/*_front.csv (no journals committed)
    reproduces the committed comparison, which was computed from the journals."""
    import json

    from click.testing import CliRunner

    from seattune.cli import cli

    shipped = ROOT / "results" / "pareto" / "with_recliner"
    fronts = sorted(str(p) for p in shipped.glob("*_front.csv"))
    r = CliRunner().invoke(cli, ["pareto", *fronts, "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "front_comparison.csv").read_bytes() == (shipped / "front_comparison.csv").read_bytes()
    mine, committed = (json.loads((d / "summary.json").read_text()) for d in (tmp_path, shipped))
    assert mine["comparison"] == committed["comparison"] and mine["studies"] == committed["studies"]
    assert "largest (at neck measure 35.41 % of capping)" in r.output and "better by 3.06 cm" in r.output


def test_pareto_refuses_a_csv_that_is_not_a_front_file(tmp_path):
    from click.testing import CliRunner

    from seattune.cli import cli

    bad = tmp_path / "scores.csv"
    bad.write_text("a,b\n1,2\n")
    r = CliRunner().invoke(cli, ["pareto", str(bad), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "scores.csv" in r.output and "_front.csv" in r.output
    broken = tmp_path / "x_front.csv"
    broken.write_text("trial,weighted_capping_percent,packaging_seatback_top_cm\n3,nan,2\n")
    r = CliRunner().invoke(cli, ["pareto", str(broken), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "x_front.csv:2" in r.output


# ------------------------------------------------------------------ names, units and totals
def test_evaluate_csv_columns_carry_units_and_the_total_is_labelled_a_sum(tmp_path):
    """The criteria columns name their units (from each criterion's declared unit); the printed
    total is the sum of the rows' points over the pulses, and says so."""
    import csv
    import re

    from click.testing import CliRunner

    from seattune.cli import cli
    from seattune.criteria.definitions import DEFINITIONS
    from seattune.criteria.whiplash import criteria_from_row

    out = tmp_path / "e.csv"
    res = CliRunner().invoke(cli, ["evaluate", "--seat", "passive", "--pulses", "SN16,TR24", "--out", str(out)])
    assert res.exit_code == 0, res.output
    rows = list(csv.DictReader(out.open()))
    header = list(rows[0])
    for column, key, unit in (("NIC_m2_s2", "NIC", "m^2/s^2"), ("Fsh_pos_n", "Fsh_pos", "N"), ("MyU_nm", "MyU", "N*m"),
                              ("T1a_g", "T1a", "g"), ("HrCt_ms", "HrCt", "ms"), ("vr_m_s", "vr", "m/s"),
                              ("xsp_max_cm", "xsp_max_cm", "cm"), ("NDI_neg_deg", "NDI_neg", "deg")):
        assert column in header and DEFINITIONS[key].unit == unit, (column, header)
    assert "score_points" in header
    assert "NIC" not in header and "score" not in header and "Nkm" in header
    total = sum(float(r["score_points"]) for r in rows)
    m = re.search(r"2/2 pulses, total score ([\d.]+) points \(sum over the 2 pulses, mean ([\d.]+) per pulse", res.output)
    assert m and float(m.group(1)) == pytest.approx(total, abs=0.006) and float(m.group(2)) == pytest.approx(
        total / 2, abs=6e-4), res.output
    # rows written before the units (plain names) and after read alike
    new = criteria_from_row(rows[0])
    old = criteria_from_row({k.split("_m2")[0] if k == "NIC_m2_s2" else k: v for k, v in rows[0].items()})
    assert new == old and new["NIC"] == float(rows[0]["NIC_m2_s2"])


# ------------------------------------------------------------------ record length and its warning
_SHORT_RECORD = """
[study]
name = "short"
seat = "passive"
seed = 3
start_from_paper = true
duration_s = 0.12

[method]
name = "random"

[budget]
n_trials = 3

[pulses]
set = "SN16,TR24"

[[objectives]]
kind = "score_margin"

[[parameters]]
name = "seat.kelvin.c"
lower = 1000.0
upper = 4000.0
"""


def test_duration_key_sets_the_record_and_its_warning_is_told_once(tmp_path):
    """``[study] duration_s`` sets the simulated record (the warning names its 0.120 s end);
    a record too short for the head's rebound warns once for the study (not per pulse, trial or
    worker), says how to lengthen it, and each trial keeps its warnings."""
    import optuna
    from click.testing import CliRunner

    from seattune.cli import cli
    from seattune.optimize.study import load_study

    f = tmp_path / "short.toml"
    f.write_text(_SHORT_RECORD)
    assert load_study(f).duration_s == 0.12
    res = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert res.output.count("no rebound peak") == 1, res.output
    assert "(0.120 s)" in res.output and "criteria warnings in 3 of 3 trials" in res.output
    assert "set [study] duration_s (now 0.12 s)" in res.output
    study = optuna.load_study(study_name="short", storage=optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(tmp_path / "short" / "journal.log"))))
    assert all("no rebound peak" in t.user_attrs["criteria_warnings"][0] for t in study.trials)
    # tune's score is labelled a weighted mean per pulse (uniform weights: the mean of the points)
    from seattune.optimize._records import pulse_records

    paper = study.trials[0]
    points = [r["score"] for r in pulse_records(paper.user_attrs["pulses"])]
    mean = f"{sum(points) / len(points):.5g}"
    assert (f"paper's parameters (trial 0): score_plus_hpl_margin = {paper.value:.5g}, weighted score {mean} "
            "(points per pulse, weighted mean over 2 pulses)") in res.output, res.output
    f.write_text(_SHORT_RECORD.replace("duration_s = 0.12", "duration_s = 0.01"))
    bad = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path)])
    assert bad.exit_code == 2 and "study.duration_s" in bad.output and "0.01" in bad.output


def test_shipped_studies_bounds_include_the_calibrated_defaults():
    """Every independent design variable of a shipped study can reach the model's calibrated
    (or paper) value: the semiactive Pareto study's recliner hardening excluded its 1.0 N m/rad."""
    from seattune.optimize.problem import base_values
    from seattune.optimize.study import load_study

    outside = []
    for path in sorted((ROOT / "studies").glob("*.toml")):
        if path.name == "calibration.toml":
            continue
        study = load_study(path)
        base = base_values(study)
        outside += [(path.name, v.name, base[v.name], v.lower, v.upper) for v in study.variables
                    if not v.step_from and v.kind != "choice" and not v.lower <= base[v.name] <= v.upper]
    assert not outside


# ------------------------------------------------------------------ the documentation a clone has
def _doc_texts() -> dict:
    return {p.relative_to(ROOT).as_posix(): p.read_text(encoding="utf-8")
            for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]}


def test_docs_name_the_objective_as_it_is_printed():
    """The objective's printed name (its label) is the one the README uses; ``score_margin``
    appears only as the study file's ``kind``."""
    import re

    from seattune.optimize.study import load_study

    label = load_study(ROOT / "studies" / "quickstart.toml").objectives[0].label
    texts = _doc_texts()
    assert label == "score_plus_hpl_margin" and label in texts["README.md"]
    loose = [(name, text[max(0, m.start() - 30):m.end()]) for name, text in texts.items()
             for m in re.finditer(r"score_margin", text) if "kind" not in text[max(0, m.start() - 10):m.start()]]
    assert not loose


def test_docs_cite_nothing_a_clone_lacks():
    """No document points at the developers' shared notes, and every docs/*.md the README links exists."""
    import re

    texts = _doc_texts()
    assert not [n for n, t in texts.items() if "shared/notes" in t or "domain.md" in t]
    for target in re.findall(r"\]\((docs/[\w.]+\.md)\)", texts["README.md"]):
        assert (ROOT / target).is_file(), target


def test_readme_commands_exist():
    """Every ``seattune X`` the README's command table names answers ``--help``."""
    import re

    from click.testing import CliRunner

    from seattune.cli import cli

    readme = _doc_texts()["README.md"]
    table = [line for line in readme.splitlines() if line.startswith("| `seattune ")]
    commands = set()
    for line in table:
        first = re.match(r"\| `seattune ([\w-]+(?: [\w-]+)?)`", line).group(1).split()
        commands.add(tuple(first))
        commands |= {(first[0], extra) if len(first) > 1 else (extra,)
                     for extra in re.findall(r"/ `([\w-]+)`", line.split("|")[1])}
    assert len(commands) >= 16
    for words in sorted(commands):
        res = CliRunner().invoke(cli, [*words, "--help"])
        assert res.exit_code == 0, (words, res.output)
