"""export-controller: the generated C of one control period, compiled with the system compiler,
fed the sensed signals of a simulated SN16 run, gives the Python model's controller states (and
so its voltage commands) to 1e-9, with the state chained in C as on a seat ECU."""

from __future__ import annotations

import ctypes
import json
import shutil
import subprocess

import numpy as np
import pytest
from click.testing import CliRunner

from seattune.cli import cli
from seattune.model.controllers import SENSED, get_controller
from seattune.pulses.library import get_pulse
from seattune.simulation.batch import simulator
from seattune.simulation.faulted import build_sensing_model
from seattune.simulation.simulator import pulse_inputs

CC = shutil.which("gcc") or shutil.which("cc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")
WARN = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror"]


def sensed_and_states(params: dict):
    """Per control period of SN16: the sensed signals the controller read and its states after
    the update, from the Python model's simulation."""
    sim = simulator("semiactive")
    pulse = get_pulse("SN16")
    X = sim.states(pulse, params)
    model, sensed_fn = build_sensing_model(sim.model.options)
    opts = sim.options
    U = pulse_inputs(pulse, opts)
    idx = [i * opts.steps_per_control for i in range(opts.n_steps // opts.steps_per_control)]
    p = np.array(sim.parameters(params).vector())
    S = np.array(sensed_fn.map(len(idx))(X[:, idx], p, U[0, idx][None], U[2, idx][None], U[5, idx][None]))
    ctrl = get_controller("paper")
    order = [list(SENSED).index(k) for k in ctrl.sensed]
    ci = [model.states.index(f"control.{k}") for k in ctrl.states]
    after = X[ci][:, [i + 1 for i in idx]]  # control states do not change within a period
    return S[order].T, after.T, ctrl


@pytest.mark.parametrize("params", [{}, {"control.Kv": 290.0, "control.Kp": 4602.0, "control.K_MR": 6.3e-4}])
def test_generated_c_matches_the_model(tmp_path, params):
    ptoml = tmp_path / "p.toml"
    ptoml.write_text("".join(f'"{k}" = {v!r}\n' for k, v in params.items()))
    out = tmp_path / "c"
    res = CliRunner().invoke(cli, ["export-controller", "--params", str(ptoml), "--out", str(out)])
    assert res.exit_code == 0, res.output
    subprocess.run([CC, *WARN, "-O2", "-o", str(out / "main"), "main.c",
                    "seattune_controller.c", "seattune_controller_casadi.c", "-lm"], cwd=out, check=True)
    S, expected, ctrl = sensed_and_states(params)
    text = "\n".join(" ".join(f"{v:.17g}" for v in row) for row in S) + "\n"
    run = subprocess.run([str(out / "main")], input=text, capture_output=True, text=True, check=True)
    got = np.array([[float(v) for v in line.split()] for line in run.stdout.splitlines()])
    assert got.shape == (len(S), 1 + len(ctrl.states))
    u = got[:, 0]
    states = got[:, 1:]
    iu = ctrl.states.index("u")
    assert u.max() > 1.0  # the damper is driven: the comparison covers the slide
    np.testing.assert_allclose(u, expected[:, iu], rtol=0, atol=1e-9)
    scale = np.maximum(1.0, np.abs(expected).max(axis=0))
    assert np.all(np.abs(states - expected) <= 1e-9 * scale)
    info = json.loads((out / "controller.json").read_text())
    assert info["operations"]["operations"] > 50 and info["states"] == list(ctrl.states)
    for k, v in params.items():
        assert info["parameters"][k] == v


def test_tuned_parameters_change_the_code(tmp_path):
    a = CliRunner().invoke(cli, ["export-controller", "--out", str(tmp_path / "a")])
    (tmp_path / "p.toml").write_text('"control.Kv" = 290.0\n')
    b = CliRunner().invoke(cli, ["export-controller", "--params", str(tmp_path / "p.toml"), "--out", str(tmp_path / "b")])
    assert a.exit_code == b.exit_code == 0
    ca_ = (tmp_path / "a" / "seattune_controller_casadi.c").read_text()
    cb = (tmp_path / "b" / "seattune_controller_casadi.c").read_text()
    assert ca_ != cb and "290" in cb and "malloc" not in cb
    bad = CliRunner().invoke(cli, ["export-controller", "--controller", "nope", "--out", str(tmp_path / "c")])
    assert bad.exit_code == 2 and "nope" in bad.output


def test_refuses_to_overwrite_an_existing_file_without_force(tmp_path):
    out = tmp_path / "c"
    out.mkdir()
    (out / "main.c").write_text("/* the user's own main */\n")
    res = CliRunner().invoke(cli, ["export-controller", "--out", str(out)])
    assert res.exit_code == 2
    line = res.output.strip()
    assert "\n" not in line and str(out / "main.c") in line and "--force" in line
    assert (out / "main.c").read_text() == "/* the user's own main */\n"
    assert sorted(p.name for p in out.iterdir()) == ["main.c"]  # nothing else written
    res = CliRunner().invoke(cli, ["export-controller", "--out", str(out), "--force"])
    assert res.exit_code == 0, res.output
    assert "seattune_controller_step" in (out / "main.c").read_text()


@pytest.mark.parametrize("period", ["1e300", "1e-12", "0.05"])
def test_control_period_outside_the_physical_range_is_refused(tmp_path, period):
    res = CliRunner().invoke(cli, ["export-controller", "--control-period", period, "--out", str(tmp_path / "c")])
    assert res.exit_code == 2 and "--control-period" in res.output and "\n" not in res.output.strip()
    assert not (tmp_path / "c").exists()


class Faults(ctypes.Structure):
    _fields_ = [("sensed_held", ctypes.c_ulong), ("sensed_clipped", ctypes.c_ulong),
                ("states_bounded", ctypes.c_ulong), ("last", ctypes.c_uint)]


def _library(tmp_path):
    """The exported controller compiled with every warning an error, as a shared library."""
    out = tmp_path / "c"
    assert CliRunner().invoke(cli, ["export-controller", "--out", str(out)]).exit_code == 0
    lib = out / "libctrl.so"
    subprocess.run([CC, *WARN, "-O2", "-fPIC", "-shared", "-o", str(lib), "seattune_controller.c",
                    "seattune_controller_casadi.c", "-lm"], cwd=out, check=True)
    subprocess.run([CC, *WARN, "-O2", "-o", "main", "main.c", "seattune_controller.c",
                    "seattune_controller_casadi.c", "-lm"], cwd=out, check=True)
    c = ctypes.CDLL(str(lib))
    c.seattune_controller_faults.restype = Faults
    return c, json.loads((out / "controller.json").read_text())


def _drive(c, S):
    """Chain the state from zeros over the sensed rows S; the states after each period."""
    c.seattune_controller_reset()
    n_states = 8
    state = (ctypes.c_double * n_states)()
    nxt = (ctypes.c_double * n_states)()
    row = (ctypes.c_double * S.shape[1])()
    out = np.empty((len(S), n_states))
    for k in range(len(S)):
        row[:] = S[k].tolist()
        assert c.seattune_controller_step(state, row, nxt) == 0
        out[k] = nxt[:]
        state[:] = nxt[:]
    return out


def test_non_finite_and_noisy_sensors_keep_the_c_finite_and_bounded(tmp_path):
    c, info = _library(tmp_path)
    S, expected, ctrl = sensed_and_states({})
    assert ctrl.states == ("active", "v_d", "x_d", "int_e", "u", "a_d", "F_c", "M_TE")
    # clean: the guards do nothing, the model's states to 1e-9 and no fault counted
    clean = _drive(c, S)
    assert np.all(np.abs(clean - expected) <= 1e-9 * np.maximum(1.0, np.abs(expected).max(axis=0)))
    f = c.seattune_controller_faults()
    assert (f.sensed_held, f.sensed_clipped, f.states_bounded) == (0, 0, 0)
    # a NaN or inf sample is the signal's last finite value held: the same as feeding that value
    rng = np.random.default_rng(7)
    bad = S.copy()
    held = S.copy()
    hits = [(int(k), int(j)) for k, j in zip(rng.integers(60, 200, 40), rng.integers(0, S.shape[1], 40))]
    for n, (k, j) in enumerate(sorted(set(hits))):
        bad[k, j] = (np.nan, np.inf, -np.inf)[n % 3]
    for k in range(len(S)):
        for j in range(S.shape[1]):
            if not np.isfinite(bad[k, j]):
                held[k, j] = held[k - 1, j]
    got = _drive(c, bad)
    assert c.seattune_controller_faults().sensed_held == len(set(hits))
    np.testing.assert_array_equal(got, _drive(c, held))
    assert np.isfinite(got).all() and got[:, 4].max() > 1.0
    # 10 s of noise at the 0.1 ms period, with spikes, NaN and inf: finite, within the stated bounds
    n = 100_000
    noise = rng.normal(0.0, 1.0, (n, S.shape[1])) * np.abs(S).max(axis=0) * 3
    spikes = rng.random(noise.shape) < 0.01
    noise[spikes] = rng.choice([np.nan, np.inf, -np.inf, 1e300, -1e300, 1e-300], spikes.sum())
    got = _drive(c, noise)
    assert np.isfinite(got).all()
    u = got[:, ctrl.states.index("u")]
    assert u.min() >= 0.0 and u.max() <= 9.0 and u.max() > 0.0  # the damper's 0..9 V
    bounds = {"v_d": 20.0, "x_d": 20.0, "int_e": 1.0, "F_c": 1e5}  # model/codegen.py
    for k, b in bounds.items():
        assert np.abs(got[:, ctrl.states.index(k)]).max() <= b
        assert info["bounds"]["states"][k] == [-b, b]
    assert np.abs(got[:, ctrl.states.index("x_d")]).max() == 20.0  # the unguarded code drifted to -1118 m
    f = c.seattune_controller_faults()
    assert f.sensed_held == int((~np.isfinite(noise)).sum()) and f.sensed_clipped > 0
    # the shipped main reads "nan" and "inf" like numbers and reports the guards on stderr
    text = "\n".join(" ".join(f"{v:.17g}" for v in r) for r in bad) + "\n"
    run = subprocess.run([str(tmp_path / "c" / "main")], input=text, capture_output=True, text=True, check=True)
    lines = np.array([[float(v) for v in ln.split()] for ln in run.stdout.splitlines()])
    assert np.isfinite(lines).all() and f"{len(set(hits))} non-finite sensed values held" in run.stderr
