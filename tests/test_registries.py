"""Issue #21 ask 3 and part of 4: one definition per criterion, objective kind and constraint,
the default protocol spelled once, no import cycle between the run and its workers, and
user-facing ValueErrors turned into the SeattuneError tree."""

from __future__ import annotations

import ast
import dataclasses
import io
import tokenize
from pathlib import Path

import pytest
from click.testing import CliRunner

from conftest import error_line, small_study_text
from seattune.cli import cli
from seattune.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIRS = ("seattune", "pulses", "model", "simulation", "criteria", "scoring", "optimize", "benchmarks")


def test_criteria_keys_record_fields_and_units_are_those_of_the_definitions():
    from seattune.criteria import CRITERIA_KEYS, Criteria
    from seattune.criteria.definitions import DEFINITIONS
    from seattune.criteria.schema import REQUIRED_CHANNELS
    from seattune.optimize.calibration_plots import CRITERION_UNITS

    fields = dataclasses.fields(Criteria)
    assert tuple(f.name for f in fields) == CRITERIA_KEYS == tuple(DEFINITIONS)
    # None-able exactly where a criterion reads a channel a time series may lack (schema's flag)
    optional = {f.name for f in fields if f.type != float}
    assert optional == {k for k, d in DEFINITIONS.items() if not set(d.channels) <= set(REQUIRED_CHANNELS)}
    assert optional == {"NDI_neg", "NDI_pos", "xsp_max_cm", "xsb_max_cm", "seatback_rot_max_deg"}
    # the figure's units: the definition's, typeset (the paper's Table 5)
    assert CRITERION_UNITS == {**{k: d.unit for k, d in DEFINITIONS.items()}, "NIC": "m²/s²", "MyU": "N·m",
                               "MyL": "N·m"}
    for k, d in DEFINITIONS.items():
        assert f"{k} ({d.unit}): {d.description}." in Criteria.__doc__


def test_objective_kinds_of_a_study_file_are_the_registry_s():
    from seattune.optimize.objectives import OBJECTIVES
    from seattune.optimize.study import OBJECTIVE_KINDS

    assert OBJECTIVE_KINDS == {name: k.direction for name, k in OBJECTIVES.items()}
    assert [k for k, o in OBJECTIVES.items() if not o.smooth] == ["robustness"]


def test_constraint_names_and_limits_follow_the_registry_order(tmp_path):
    from seattune.optimize.problem import constraint_limits, constraint_names
    from seattune.optimize.study import load_study

    f = tmp_path / "c.toml"
    f.write_text(small_study_text("c", 2) + "\n[constraints]\nmax_seatpan_stroke_cm = 11.0\n"
                 "max_seatback_rotation_deg = 30.0\nno_capping = true\n")
    c = load_study(f).constraints
    assert constraint_names(c) == ["seatpan_stroke_cm", "seatback_rotation_deg", "capped_pulses"]
    assert constraint_limits(c) == [11.0, 30.0, 0.0]


def _string_literals(path: Path) -> list[tuple[int, str]]:
    out = []
    for tok in tokenize.generate_tokens(io.StringIO(path.read_text(encoding="utf-8")).readline):
        if tok.type == tokenize.STRING:
            try:
                out.append((tok.start[0], ast.literal_eval(tok.string)))
            except (ValueError, SyntaxError):  # f-strings
                pass
    return out


def test_the_default_protocol_name_is_spelled_once_in_the_code():
    found = [f"{p.relative_to(ROOT)}:{line}" for d in PACKAGE_DIRS for p in sorted((ROOT / d).rglob("*.py"))
             for line, text in _string_literals(p) if text == "kaya2024"]
    assert len(found) == 1 and found[0].startswith("scoring/euroncap.py:"), found


def test_cli_protocol_options_default_to_the_constant():
    from seattune.scoring import DEFAULT_PROTOCOL

    for command in ("criteria", "simulate", "evaluate", "sensitivity"):
        opt = next(p for p in cli.commands[command].params if p.name == "protocol")
        assert opt.default == DEFAULT_PROTOCOL == "kaya2024", command


def _imports(path: Path) -> list[tuple[str, bool]]:
    """(module imported, inside a function) of every import of the file."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    local = {id(n) for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
             for n in ast.walk(f)}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            out += [(node.module, id(node) in local)] + [(f"{node.module}.{a.name}", id(node) in local)
                                                         for a in node.names]
        elif isinstance(node, ast.Import):
            out += [(a.name, id(node) in local) for a in node.names]
    return out


def test_the_workers_and_the_storage_do_not_import_the_run_and_the_run_imports_them_at_the_top():
    opt = ROOT / "optimize"
    for name in ("_workers.py", "_storage.py"):
        assert not [m for m, _ in _imports(opt / name) if m.startswith("seattune.optimize._runner")], name
    assert not [m for m, _ in _imports(opt / "_storage.py") if m.startswith("seattune.optimize._workers")]
    runner = _imports(opt / "_runner.py")
    assert ("seattune.optimize._workers.run_processes", False) in runner
    assert not [m for m, local in runner if local and m.startswith("seattune.optimize._workers")]


def test_simulation_options_out_of_range_name_the_key_and_the_range():
    from seattune.simulation.simulator import SimulationOptions

    with pytest.raises(InputError, match=r"^step_s: 0\.01 s: expected a step in \(0, 1e-3\] s$"):
        SimulationOptions(step_s=0.01)
    with pytest.raises(InputError, match=r"^duration_s: 3\.0 s: expected a duration in \(step_s, 2\] s$"):
        SimulationOptions(duration_s=3.0)
    with pytest.raises(InputError, match=r"^control_period_s: 0\.00015 s: expected a whole multiple"):
        SimulationOptions(control_period_s=1.5e-4)


def test_a_gradient_run_of_a_two_objective_study_is_one_line_naming_the_study(tmp_path):
    f = tmp_path / "two.toml"
    f.write_text(small_study_text("two", 3) + '\n[[objectives]]\nkind = "packaging"\n')
    r = CliRunner().invoke(cli, ["tune", str(f), "--gradient", "--results", str(tmp_path / "res")])
    assert error_line(r) == f"Error: {f}: objectives: 2 objectives: gradient-based tuning needs one"


def test_the_smooth_objective_of_a_robustness_study_is_an_input_error_naming_the_study(tmp_path):
    import numpy as np

    from seattune.optimize.problem import TuningProblem
    from seattune.optimize.smooth_objective import build_smooth_objective
    from seattune.optimize.study import load_study

    f = tmp_path / "rob.toml"
    f.write_text(small_study_text("rob", 3).replace('kind = "score"', 'kind = "robustness"'))
    problem = TuningProblem(load_study(f))
    with pytest.raises(InputError) as exc:
        build_smooth_objective(problem, np.zeros(1), 0.01, jit=False)
    assert str(exc.value) == (f"{f}: objectives[0].kind: 'robustness' has no smooth form (robustness): "
                              "use a black-box method")
