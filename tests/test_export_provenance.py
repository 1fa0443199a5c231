"""Export from what the trial stored: every model parameter it simulated with, its occupant,
controller, protocol and model hash; nothing simulated again, no default of today in the file
(issue 20 section 5). Checked on real `seattune tune` journals."""

from __future__ import annotations

import logging
import tomllib

import optuna
from click.testing import CliRunner

from conftest import small_study_text
from seattune.cli import cli


def _tune(tmp_path, name="stored", n=2):
    f = tmp_path / f"{name}.toml"
    f.write_text(small_study_text(name, n) + '\n[fixed]\n"control.K_MR" = 0.003\n')
    r = CliRunner().invoke(cli, ["-q", "tune", str(f), "--results", str(tmp_path)])
    assert r.exit_code == 0, r.output
    return f


def _study(tmp_path, name="stored"):
    from seattune.optimize._runner import open_storage

    return optuna.load_study(study_name=name, storage=open_storage(str(tmp_path / name / "journal.log")))


def _export(tmp_path, f, out, trial="1"):
    return CliRunner().invoke(cli, ["export", str(f), "--trial", trial, "--out", str(out), "--results", str(tmp_path)])


def _refuse_simulation(monkeypatch):
    """From now on every way a pulse gets simulated raises: export must not get there."""
    from seattune.optimize import problem
    from seattune.simulation import simulator

    def refuse(*args, **kwargs):
        raise AssertionError("simulated")

    monkeypatch.setattr(problem, "evaluate_pulses", refuse)
    monkeypatch.setattr(simulator.Simulator, "run", refuse)


def test_each_trial_stores_every_parameter_its_occupant_controller_protocol_and_model(tmp_path):
    from seattune.model.system import model_parameters
    from seattune.optimize import _provenance

    _tune(tmp_path)
    st = _study(tmp_path)
    decl = model_parameters("semiactive", controller="paper")
    for t in st.trials:
        values, base = _provenance.resolved_values(st, t)
        assert list(values) == [p.name for p in decl]  # all of them, not only the tuned one
        assert values["control.Kv"] == t.params["control.Kv"] and values["control.K_MR"] == 0.003
        assert (base["occupant"], base["controller"], base["protocol"]) == ("m50", "paper", "kaya2024")
        assert base["model_hash"] == _provenance.model_hash("semiactive", "paper", "m50")
        assert len(str(t.user_attrs[_provenance.RESOLVED_ATTR])) < 300  # compact: the base is stored once


def test_export_writes_the_stored_vector_without_simulating(tmp_path, monkeypatch):
    from seattune.optimize import _provenance

    f = _tune(tmp_path)
    _refuse_simulation(monkeypatch)
    st = _study(tmp_path)
    out = tmp_path / "t1.toml"
    r = _export(tmp_path, f, out)
    assert r.exit_code == 0, r.output
    doc = tomllib.loads(out.read_text())
    stored, base = _provenance.resolved_values(st, st.trials[1])
    assert {k: v["value"] for k, v in doc["parameters"].items()} == stored  # exactly, every parameter
    prov = doc["provenance"]
    assert prov["trial"] == 1 and prov["seed"] == 3 and len(prov["study_file_sha256"]) == 64
    assert (prov["occupant"], prov["controller"], prov["protocol"]) == ("m50", "paper", "kaya2024")
    assert prov["model_hash"] == prov["model_hash_now"] == base["model_hash"] and prov["model_changed"] is False
    assert prov["trial_package_version"] and prov["trial_git_commit"] and prov["package_version"]
    assert doc["objectives"]["weighted_score_points"] == st.trials[1].value
    assert doc["results"][0]["name"] == "SN16" and doc["results"][0]["criteria"]["NIC"] > 0  # as recorded


def test_a_default_changed_since_the_trial_does_not_reach_the_export(tmp_path, monkeypatch):
    from seattune.model import system

    f = _tune(tmp_path)
    real = system.model_parameters
    gap = {p.name: p.default for p in real("semiactive", controller="paper")}["seat.headrest.gap"]

    def changed(*args, **kwargs):  # today's default of a parameter the study does not set
        from dataclasses import replace

        return tuple(replace(p, default=p.default + 0.01) if p.name == "seat.headrest.gap" else p
                     for p in real(*args, **kwargs))

    monkeypatch.setattr(system, "model_parameters", changed)
    _refuse_simulation(monkeypatch)
    out = tmp_path / "t0.toml"
    r = _export(tmp_path, f, out, trial="0")
    assert r.exit_code == 0, r.output
    assert tomllib.loads(out.read_text())["parameters"]["seat.headrest.gap"]["value"] == gap


def test_a_changed_model_is_warned_about_and_recorded(tmp_path, monkeypatch, caplog):
    from seattune.optimize import _provenance

    f = _tune(tmp_path)
    _refuse_simulation(monkeypatch)
    monkeypatch.setattr(_provenance, "model_hash", lambda *a: "0123456789abcdef")
    out = tmp_path / "t1.json"
    with caplog.at_level(logging.WARNING):
        r = _export(tmp_path, f, out)
    assert r.exit_code == 0, r.output
    assert "0123456789abcdef" in caplog.text and "may not give the trial's results" in caplog.text
    import json

    prov = json.loads(out.read_text())["provenance"]
    assert prov["model_changed"] is True and prov["reproduced"] is False
    assert prov["model_hash_now"] == "0123456789abcdef" != prov["model_hash"]


def test_an_old_journal_without_stored_parameters_is_simulated_again_with_a_warning(tmp_path, monkeypatch, caplog):
    from seattune.optimize import _provenance

    monkeypatch.setattr(_provenance.TrialRecorder, "attrs", lambda self, ostudy, overrides: {})  # as before
    f = _tune(tmp_path, name="old")
    assert _provenance.RESOLVED_ATTR not in _study(tmp_path, "old").trials[1].user_attrs
    out = tmp_path / "old.toml"
    with caplog.at_level(logging.WARNING):
        r = _export(tmp_path, f, out)
    assert r.exit_code == 0, r.output
    assert "stores no parameter vector" in caplog.text
    prov = tomllib.loads(out.read_text())["provenance"]
    assert prov["parameters_from"].startswith("simulated again") and prov["reproduced"] is True


def test_the_committed_parameter_files_match_their_study_files():
    """results/robust's exported files name the hash of the study file they came from: it is
    the hash of that file as committed (a comment added to it later had broken this)."""
    from pathlib import Path

    from seattune.optimize.study import load_study

    root = Path(__file__).resolve().parents[1]
    for name in ("best.toml", "quickstart_best.toml"):
        prov = tomllib.loads((root / "results" / "robust" / name).read_text())["provenance"]
        assert load_study(root / prov["study_file"]).file_sha256 == prov["study_file_sha256"], name
