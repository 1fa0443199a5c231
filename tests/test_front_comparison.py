"""compare_fronts, the library call behind ``seattune pareto``: its named fields on constructed
front files with hand-computed hypervolumes and comparisons, its errors, and the command line
printing exactly what the returned object says."""

from __future__ import annotations

import dataclasses
import json

import pytest
from click.testing import CliRunner

from seattune.cli import cli
from seattune.errors import InputError
from seattune.optimize.front_comparison import FrontComparison, compare_fronts
from seattune.optimize.front_files import FrontTrial, write_front_file
from conftest import error_line

CAP, TOP = "weighted_capping_percent", "packaging_seatback_top_cm"  # both minimised; reference (100, 50)

# (neck measure, packaging) of each front; against (100, 50) the staircase areas are
# A: (100-40)(50-30) + (100-60)(30-20) = 1200 + 400 = 1600
# B: (100-30)(50-40) + (100-50)(40-25) + (100-70)(25-15) = 700 + 750 + 300 = 1750
FRONT_A = [(40.0, 30.0), (60.0, 20.0)]
FRONT_B = [(30.0, 40.0), (50.0, 25.0), (70.0, 15.0)]


def _front(path, points, objectives=(CAP, TOP)):
    """A front file written by the project's writer: trials numbered 10, 11, ... with one variable."""
    trials = [FrontTrial(10 + i, v, {"control.Kv": 100.0 + i}) for i, v in enumerate(points)]
    write_front_file(path, objectives, trials, ["control.Kv"])
    return str(path)


@pytest.fixture
def two_fronts(tmp_path):
    return _front(tmp_path / "a" / "aa_front.csv", FRONT_A), _front(tmp_path / "b" / "bb_front.csv", FRONT_B)


def test_named_fields_hold_the_fronts_hypervolumes_and_the_comparison(two_fronts):
    fc = compare_fronts(two_fronts, paper_designs=False)
    assert isinstance(fc, FrontComparison)
    assert fc.objectives == (CAP, TOP) and fc.directions == ("minimize", "minimize")
    assert fc.reference_point == (100.0, 50.0)  # the fixed default, not from the data
    assert list(fc.studies) == ["aa", "bb"]
    a, b = fc.studies["aa"], fc.studies["bb"]
    assert a.hypervolume == 1600.0 and b.hypervolume == 1750.0
    assert a.values.tolist() == [list(p) for p in FRONT_A] and [t.number for t in b.front] == [10, 11, 12]
    assert b.params == [{"control.Kv": 100.0}, {"control.Kv": 101.0}, {"control.Kv": 102.0}]
    assert a.variables == ("control.Kv",) and a.seat is None
    # no summary.json or history beside the files: no history, so convergence is unknown
    assert a.history == () and a.trials == 2 and a.convergence.change is None and not a.convergence.converged
    # no seats recorded: the first front given is the baseline
    c = fc.comparison
    assert (c["baseline"], c["candidate"], c["interpolation"]) == ("aa", "bb", "staircase")
    # at neck measure 40, 45, 50, 55, 60 the staircases attain A: 30 30 30 30 20, B: 40 40 25 25 25
    first = c["at_equal_first"]
    assert first["overlap"] == [40.0, 60.0]
    assert [r["level"] for r in first["levels"]] == [40.0, 45.0, 50.0, 55.0, 60.0]
    assert [r["improvement"] for r in first["levels"]] == [-10.0, -10.0, 5.0, 5.0, -5.0]
    assert fc.paper_designs == {}
    with pytest.raises(dataclasses.FrozenInstanceError):
        fc.comparison = None


def test_a_given_reference_point_bounds_the_hypervolume(two_fronts):
    fc = compare_fronts(two_fronts, reference=(80, 40), paper_designs=False)
    # A: (80-40)(40-30) + (80-60)(30-20) = 600; B: (30, 40) is not better than 40 in packaging:
    # (80-50)(40-25) + (80-70)(25-15) = 550
    assert fc.reference_point == (80.0, 40.0)
    assert fc.studies["aa"].hypervolume == 600.0 and fc.studies["bb"].hypervolume == 550.0
    assert fc.summary()["reference_point_reason"] == ["given with --reference"] * 2


def test_mismatched_objectives_name_the_study(tmp_path, two_fronts):
    other = _front(tmp_path / "c" / "cc_front.csv", FRONT_A, objectives=(CAP, "packaging_seatpan_cm"))
    with pytest.raises(InputError) as exc:
        compare_fronts([two_fronts[0], other], paper_designs=False)
    assert exc.value.where == "cc"
    assert "packaging_seatpan_cm" in exc.value.problem and "differ from" in exc.value.problem
    assert error_line(CliRunner().invoke(cli, ["pareto", two_fronts[0], other, "--out", str(tmp_path / "o")])) == (
        f"Error: cc: objectives {[CAP, 'packaging_seatpan_cm']} (['minimize', 'minimize']) differ from "
        f"{[CAP, TOP]} (['minimize', 'minimize'])")
    assert not (tmp_path / "o").exists()  # nothing written


def test_unknown_objectives_name_the_file_or_the_reference(tmp_path):
    unknown = _front(tmp_path / "u" / "uu_front.csv", FRONT_A, objectives=(CAP, "mystery"))
    with pytest.raises(InputError) as exc:
        compare_fronts([unknown], paper_designs=False)
    assert exc.value.where == unknown and "'mystery'" in exc.value.problem  # no direction known for it
    # a known direction but no fixed reference point: give one
    margin = _front(tmp_path / "m" / "mm_front.csv", FRONT_A, objectives=(CAP, "score_plus_margin_points"))
    with pytest.raises(InputError) as exc:
        compare_fronts([margin], paper_designs=False)
    assert exc.value.where == "reference" and "score_plus_margin_points" in exc.value.problem
    assert compare_fronts([margin], reference=(100, 40), paper_designs=False).studies["mm"].hypervolume == 0.0
    out = str(tmp_path / "o")
    assert error_line(CliRunner().invoke(cli, ["pareto", margin, "--out", out])) == (
        "Error: --reference: no fixed default reference for score_plus_margin_points: give one, 'A,B'")
    assert error_line(CliRunner().invoke(cli, ["pareto", margin, "--out", out, "--reference", "1,nan"])) == (
        "Error: --reference: '1,nan': expected two finite numbers 'A,B'")
    with pytest.raises(InputError, match="interpolation"):
        compare_fronts([margin], interpolation="cubic")


def test_the_cli_prints_the_summary_lines_and_writes_what_write_writes(tmp_path, two_fronts):
    fc = compare_fronts(two_fronts, paper_designs=False)
    out = tmp_path / "cli"
    r = CliRunner().invoke(cli, ["pareto", *two_fronts, "--out", str(out), "--no-paper-designs"])
    assert r.exit_code == 0, r.output
    assert r.output.splitlines() == [*fc.summary_lines(), f"written to {out}"]
    lines = fc.summary_lines()
    assert lines[1].startswith("aa: 2 non-dominated feasible trials of 2, hypervolume 1600; convergence unknown")
    assert "  at neck measure 45 % of capping: aa 30, bb 40 cm: bb WORSE by 10 cm (33.3 % of aa's)" in lines
    summary = json.loads((out / "summary.json").read_text())
    assert summary == json.loads(json.dumps(fc.summary()))
    assert summary["studies"]["bb"]["hypervolume"] == 1750.0
    lib = tmp_path / "lib"
    fc.write(lib)
    written = sorted(p.name for p in out.iterdir())
    assert written == sorted(p.name for p in lib.iterdir()) == [
        "aa_front.csv", "bb_front.csv", "front_comparison.csv", "front_comparison.png", "fronts.png",
        "hypervolume_history.csv", "hypervolume_history.png", "summary.json"]
    for name in written:
        assert (out / name).read_bytes() == (lib / name).read_bytes(), name
    # what was written reads back as the same fronts (with the summary beside them now)
    again = compare_fronts([str(out / "aa_front.csv"), str(out / "bb_front.csv")], paper_designs=False)
    assert again.summary() == fc.summary()
