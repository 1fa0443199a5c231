"""Fault scenarios (model/faults.py, simulation/faulted.py): each effect against something known
independently: the exact model by another route (K_MR = 0 gives 0 V throughout, as a lost power
supply must; a 500 Hz control rate is SimulationOptions(control_period_s=2e-3)), hand-computed
sensor chains, and the passive seat, which no sensor or damper fault can reach."""

from __future__ import annotations

import csv

import casadi as ca
import numpy as np
import pytest
from click.testing import CliRunner

from seattune.cli import cli
from seattune.errors import InputError
from seattune.model import faults as F
from seattune.pulses.library import get_pulse
from seattune.simulation import faulted as FS
from seattune.simulation.batch import simulator
from seattune.simulation.simulator import SimulationOptions, Simulator

SHIPPED = "studies/faults/prototype.toml"
CHANNELS = ("upper_neck_fx_n", "upper_neck_fz_n", "seatpan_x_m", "head_ax_m_s2", "control_u_v", "damper_force_n")


def sc(*effects, seed=7, name="s"):
    return F.Scenario(name, tuple(F._effect("test", e) for e in effects), seed)


def close(a, b, rel=1e-9):
    for k in CHANNELS:
        x, y = a.timeseries[k], b.timeseries[k]
        assert np.max(np.abs(x - y)) <= rel * max(1.0, np.max(np.abs(y))), k


@pytest.fixture(scope="module")
def sn16():
    return get_pulse("SN16")


def test_nominal_is_the_model(sn16):
    # at the 1 ms control period: at 10 kHz the fault chain's round-off flips one controller
    # decision at 112 ms on SN16 (u by 4.9 V, the neck shear by 0.5 N afterwards; docs/model.md,
    # "Round-off and the controller's switching"); the chain itself adds exact zeros at nominal
    opts = SimulationOptions(control_period_s=1e-3)
    close(FS.run_scenario("semiactive", None, sn16, F.NOMINAL, options=opts),
          Simulator(simulator("semiactive").model, opts).run(sn16))


def test_power_loss_at_T0_is_zero_volts_throughout(sn16):
    # K_MR = 0 makes (16) give u = clip(0, 0, 9) = 0 V in every period: the damper unpowered
    ref = simulator("semiactive").run(sn16, {"control.K_MR": 0.0})
    assert np.all(ref.timeseries["control_u_v"] == 0)
    got = FS.run_scenario("semiactive", None, sn16, sc({"kind": "power_loss", "time_ms": 0}))
    close(got, ref)
    # a stroke sensor reading 1 m short never senses the slide: no voltage either
    close(FS.run_scenario("semiactive", None, sn16, sc({"kind": "bias", "signal": "seatpan_rear", "value": -1.0})), ref)
    # and the nominal seat does apply a voltage (the test can fail)
    assert FS.run_scenario("semiactive", None, sn16, F.NOMINAL).timeseries["control_u_v"].max() > 1.0


def test_power_loss_and_stuck_voltage_from_their_time(sn16):
    t = simulator("semiactive").run(sn16).timeseries["time_s"]
    lost = FS.run_scenario("semiactive", None, sn16, sc({"kind": "power_loss", "time_ms": 60})).timeseries
    nominal = FS.run_scenario("semiactive", None, sn16, F.NOMINAL).timeseries
    assert np.all(lost["control_u_v"][t >= 0.060 - 1e-9] == 0)
    before = t < 0.060 - 1e-9
    np.testing.assert_array_equal(lost["control_u_v"][before], nominal["control_u_v"][before])
    stuck = FS.run_scenario("semiactive", None, sn16, sc({"kind": "voltage_stuck", "time_ms": 60, "volts": 4.5}))
    assert np.all(stuck.timeseries["control_u_v"][t >= 0.060 - 1e-9] == 4.5)


def test_control_rate_is_the_simulation_option(sn16):
    ref = simulator("semiactive", options=SimulationOptions(control_period_s=2e-3)).run(sn16)
    close(FS.run_scenario("semiactive", None, sn16, sc({"kind": "control_rate", "hz": 500})), ref)


def test_noise_is_seeded_and_reproduced(sn16):
    noisy = lambda seed: FS.run_scenario("semiactive", None, sn16,
                                         sc({"kind": "noise", "signal": "a", "std": 5.0}, seed=seed)).timeseries
    a, b, c = noisy(1), noisy(1), noisy(2)
    np.testing.assert_array_equal(a["control_u_v"], b["control_u_v"])
    assert np.max(np.abs(a["control_u_v"] - c["control_u_v"])) > 0.1
    zero = FS.run_scenario("semiactive", None, sn16, sc({"kind": "noise", "signal": "a", "std": 0.0}))
    close(zero, FS.run_scenario("semiactive", None, sn16, F.NOMINAL))


def test_passive_seat_is_unaffected_by_every_shipped_scenario(sn16):
    ref = simulator("passive").run(sn16)
    for s in F.load_fault_set(SHIPPED).scenarios:
        got = FS.run_scenario("passive", None, sn16, s)
        for k in CHANNELS:
            np.testing.assert_array_equal(got.timeseries[k], ref.timeseries[k], err_msg=f"{s.name}: {k}")


def _chain(scenario, period, true_seq, noise_seq=None):
    """Run the sensor chain numerically over a sequence of true values of every signal."""
    f = ca.SX.sym("f", F.N_FAULT)
    n = ca.SX.sym("n", len(F.SIGNALS))
    m = ca.SX.sym("m", F.N_MEMORY)
    t = ca.SX.sym("t")
    tr = ca.SX.sym("true", len(F.SIGNALS))
    meas, mem = F.sensor_chain({s: tr[i] for i, s in enumerate(F.SIGNALS)}, f, n, m, t)
    fn = ca.Function("chain", [tr, f, n, m, t], [ca.vertcat(*[meas[s] for s in F.SIGNALS]), ca.vertcat(*mem, m[-1])])
    fv = scenario.fault_vector(period)
    mv = np.zeros(F.N_MEMORY)
    out = []
    for k, x in enumerate(true_seq):
        nv = noise_seq[k] if noise_seq is not None else np.zeros(len(F.SIGNALS))
        y, mv = fn(np.full(len(F.SIGNALS), x), fv, nv, mv, k * period)
        out.append(np.array(y).ravel())
        mv = np.array(mv).ravel()
    return np.array(out)  # periods x signals


def test_sensor_chain_by_hand():
    ramp = [10.0, 11.0, 12.0, 13.0, 14.0, 15.0, 16.0]
    ia = F.SIGNALS.index("a")
    # delay 3 periods: the first sample fills the line (at rest before T0), then the ramp 3 late
    d = _chain(sc({"kind": "delay", "signal": "a", "ms": 3}), 1e-3, ramp)[:, ia]
    np.testing.assert_array_equal(d, [10, 10, 10, 10, 11, 12, 13])
    # gain, bias, quantisation: round((1 - 0.5) x + 0.3, step 2)
    g = _chain(sc({"kind": "gain", "signal": "a", "error": -0.5}, {"kind": "bias", "signal": "a", "value": 0.3},
                  {"kind": "quantisation", "signal": "a", "step": 2.0}), 1e-3, ramp)[:, ia]
    np.testing.assert_array_equal(g, [6, 6, 6, 6, 8, 8, 8])  # 5.3 5.8 6.3 6.8 7.3 7.8 8.3
    # dropout over [2 ms, 5 ms): the value received at 1 ms is held
    h = _chain(sc({"kind": "dropout", "signal": "all", "start_ms": 2, "end_ms": 5}), 1e-3, ramp)
    np.testing.assert_array_equal(h[:, ia], [10, 11, 11, 11, 11, 15, 16])
    assert np.all(h == h[:, :1])  # "all": every signal alike
    # noise: std x the draw, on that signal only
    draws = np.zeros((len(ramp), len(F.SIGNALS)))
    draws[:, ia] = np.arange(len(ramp))
    z = _chain(sc({"kind": "noise", "signal": "a", "std": 0.5}), 1e-3, ramp, draws)
    np.testing.assert_allclose(z[:, ia], np.array(ramp) + 0.5 * np.arange(len(ramp)))
    np.testing.assert_array_equal(z[:, F.SIGNALS.index("v")], ramp)


def test_command_chain_by_hand():
    f = sc({"kind": "compute_delay"}).fault_vector(1e-3)
    mem = np.zeros(F.N_MEMORY)
    mem[-1] = 3.0  # last period's command
    u, pending = F.command_chain(5.0, f, mem, 0.01)
    assert float(u) == 3.0 and float(pending) == 5.0
    f = sc({"kind": "voltage_stuck", "time_ms": 10, "volts": 4.5}, {"kind": "power_loss", "time_ms": 20}).fault_vector(1e-3)
    assert [float(F.command_chain(5.0, f, mem, t)[0]) for t in (0.009, 0.010, 0.019, 0.020)] == [5.0, 4.5, 4.5, 0.0]


@pytest.mark.parametrize("text, where", [
    ('seed = 1\n[[scenario]]\nname = "x"\neffects = [{kind = "warp"}]', "effects[0].kind"),
    ('[[scenario]]\nname = "x"\neffects = [{kind = "noise", signal = "q", std = 1}]', "effects[0].signal"),
    ('[[scenario]]\nname = "x"\neffects = [{kind = "noise", signal = "all", std = 1}]', "effects[0].signal"),
    ('[[scenario]]\nname = "x"\neffects = [{kind = "delay", signal = "a", ms = 0.15}]', "delay on a"),
    ('[[scenario]]\nname = "x"\neffects = [{kind = "delay", signal = "a", ms = 3}, {kind = "control_rate", hz = 500}]',
     "delay on a"),
    ('[[scenario]]\nname = "x"\neffects = [{kind = "voltage_stuck", time_ms = 0, volts = 12}]', "effects[0].volts"),
    ('[[scenario]]\nname = "x"\neffects = [{kind = "dropout", signal = "a", start_ms = 5, end_ms = 5}]', "end_ms"),
    ('[[scenario]]\nname = "x"\n[[scenario]]\nname = "x"', "scenario[1].name"),
    ('seed = -1\n[[scenario]]\nname = "x"', "seed"),
    ('[[scenario]]\nname = "x"\neffects = [{kind = "bias", signal = "a"}]', "effects[0].value"),
])
def test_bad_fault_files_name_file_and_key(tmp_path, text, where):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError) as err:
        F.load_fault_set(path)
    assert str(path) in str(err.value) and where in str(err.value)
    res = CliRunner().invoke(cli, ["evaluate", "--seat", "semiactive", "--pulses", "SN16", "--faults", str(path),
                                   "--out", str(tmp_path / "o.csv")])
    assert res.exit_code == 2 and str(path) in res.output and len(res.output.strip().splitlines()) == 1


def test_cli_rows_per_pulse_and_scenario(tmp_path):
    out = tmp_path / "f.csv"
    res = CliRunner().invoke(cli, ["evaluate", "--seat", "semiactive", "--pulses", "SN16,TR24", "--faults", SHIPPED,
                                   "--scenario", "nominal,power_loss_T0", "--out", str(out)])
    assert res.exit_code == 0, res.output
    rows = list(csv.DictReader(out.open()))
    assert [(r["scenario"], r["name"]) for r in rows] == [("nominal", "SN16"), ("nominal", "TR24"),
                                                          ("power_loss_T0", "SN16"), ("power_loss_T0", "TR24")]
    assert {r["fault_seed"] for r in rows} == {"20240815"}
    # the nominal rows are the plain evaluation's
    plain = tmp_path / "p.csv"
    CliRunner().invoke(cli, ["evaluate", "--seat", "semiactive", "--pulses", "SN16,TR24", "--out", str(plain)])
    ref = list(csv.DictReader(plain.open()))
    for r, q in zip(rows[:2], ref):
        assert r["NIC_m2_s2"] == q["NIC_m2_s2"] and r["Ftn_n"] == q["Ftn_n"] and r["score_points"] == q["score_points"]
    bad = CliRunner().invoke(cli, ["evaluate", "--seat", "semiactive", "--pulses", "SN16", "--faults", SHIPPED,
                                   "--scenario", "nope", "--out", str(out)])
    assert bad.exit_code == 2 and "nope" in bad.output
