"""Step variables (``step_from``, optimize/space.py): a profile's set-points as increments stay
ordered whatever the sampler draws, the model sees the summed values, and the paper's design is
the defaults' increments."""

from __future__ import annotations

import math

import pytest
from click.testing import CliRunner

from conftest import small_study_text
from seattune.cli import cli
from seattune.errors import InputError
from seattune.optimize.study import load_study

STEPS = """
[[parameters]]
name = "control.a1"
lower = 50.0
upper = 90.0

[[parameters]]
name = "control.a2"
step_from = "control.a1"
lower = -40.0
upper = 0.0

[[parameters]]
name = "control.theta2"
step_from = "control.theta1"
lower = 0.0
upper = 0.02
"""


def _study(tmp_path, extra=STEPS, name="steps", n=6):
    text = small_study_text(name, n, parameters=())
    f = tmp_path / f"{name}.toml"
    f.write_text(text + extra)
    return f


def test_step_variables_resolve_to_ordered_model_values(tmp_path):
    from seattune.optimize._runner import paper_design
    from seattune.optimize.problem import TuningProblem

    study = load_study(_study(tmp_path))
    names = [v.name for v in study.variables]
    assert names == ["control.a1", "control.a2 - control.a1", "control.theta2 - control.theta1"]
    problem = TuningProblem(study)
    values = problem.parameters({"control.a1": 80.0, "control.a2 - control.a1": -25.0,
                                 "control.theta2 - control.theta1": 0.01})
    # a1 from the design, a2 = a1 - 25; theta1 is not a variable: the model default (5 deg) + 0.01
    assert values["control.a1"] == 80.0 and values["control.a2"] == 55.0
    assert values["control.theta2"] == pytest.approx(math.radians(5.0) + 0.01)
    # the paper's design (Table 2: a1 = 72, a2 = 54 m/s^2, theta 5.0 and 5.5 degrees) as steps
    paper = paper_design(study)
    assert paper["control.a1"] == 72.0 and paper["control.a2 - control.a1"] == pytest.approx(-18.0)
    assert paper["control.theta2 - control.theta1"] == pytest.approx(math.radians(0.5))
    resolved = problem.parameters(paper)
    assert resolved["control.a2"] == pytest.approx(54.0) and resolved["control.theta2"] == pytest.approx(math.radians(5.5))


def test_every_sampled_profile_is_ordered_and_the_export_has_model_values(tmp_path):
    f = _study(tmp_path)
    r = CliRunner().invoke(cli, ["tune", str(f), "--results", str(tmp_path)])
    assert r.exit_code == 0, r.output
    import optuna

    st = optuna.load_study(study_name="steps", storage=optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(tmp_path / "steps" / "journal.log"))))
    from seattune.optimize.problem import TuningProblem

    problem = TuningProblem(load_study(f))
    for t in st.trials:
        v = problem.parameters(t.params)
        assert v["control.a2"] <= v["control.a1"] and v["control.theta2"] >= math.radians(5.0)
    out = tmp_path / "best.toml"
    r = CliRunner().invoke(cli, ["export", str(f), "--results", str(tmp_path), "--trial", "0", "--out", str(out)])
    assert r.exit_code == 0, r.output
    import tomllib

    doc = tomllib.loads(out.read_text())
    assert doc["parameters"]["control.a2"]["value"] == pytest.approx(54.0)  # trial 0: the paper's design
    assert doc["provenance"]["reproduced"] is True


@pytest.mark.parametrize("extra, key, words", [
    (STEPS.replace('step_from = "control.a1"', 'step_from = "control.nope"'), "parameters[1].step_from", "control.nope"),
    (STEPS.replace('step_from = "control.a1"', 'step_from = "control.Kv"'), "parameters[1].step_from", "same unit"),
    (STEPS.replace("lower = -40.0", "lower = -400.0"), "parameters[1]", "outside its admissible range"),
    (STEPS.replace('lower = -40.0\nupper = 0.0', 'lower = -40.0\nupper = 0.0\nlog = true'), "parameters[1]",
     "linear scale"),
    (STEPS.replace('lower = -40.0\nupper = 0.0', 'lower = -40.0\nupper = 0.0\nchoices = [-20.0, -10.0]'),
     "parameters[1]", "linear scale"),
    ('\n[[parameters]]\nname = "control.a2"\nstep_from = "control.a1"\nlower = -40.0\nupper = 0.0\n'
     '\n[[parameters]]\nname = "control.a1"\nlower = 50.0\nupper = 90.0\n', "parameters[0].step_from", "list it first"),
])
def test_bad_step_variables_are_refused_naming_the_key(tmp_path, extra, key, words):
    with pytest.raises(InputError) as err:
        load_study(_study(tmp_path, extra))
    assert key in str(err.value) and words in str(err.value), str(err.value)
