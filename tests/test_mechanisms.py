"""The mechanism measures (simulation/mechanisms.py) on constructed time series with known answers,
and the command on a simulated pulse."""

import math

import numpy as np
import pytest
from click.testing import CliRunner

from seattune.simulation.mechanisms import contact_mechanism, controller_mechanism

DT = 1e-4
T = np.arange(0.0, 0.3 + DT / 2, DT)


def _half_sine(t0, t1):
    return np.where((T >= t0) & (T <= t1), np.sin(np.pi * (T - t0) / (t1 - t0)), 0.0)


def test_contact_mechanism_in_phase_shear_and_rotation():
    # contact 50-150 ms; shear and rotation the same half sine peaking at 100 ms
    shape = _half_sine(0.05, 0.15)
    ts = {"time_s": T, "hr_force_n": 100 * shape, "upper_neck_fx_n": -80 * shape,
          "seatback_rot_deg": 10 * shape}
    m = contact_mechanism(ts, DT)
    assert m.contact_start_ms == pytest.approx(50 + 100 * math.asin(0.01) / math.pi, abs=0.1)  # force > 1 N
    assert m.shear_recliner_r == pytest.approx(-1.0, abs=1e-3)  # rearward shear grows with rotation
    assert m.shear_peak_n == pytest.approx(-80, rel=1e-3)
    assert m.shear_peak_ms == pytest.approx(100, abs=0.2)
    assert m.recliner_peak_ms == pytest.approx(100, abs=0.2)
    assert m.shear_at_recliner_peak == pytest.approx(1.0, abs=1e-3)
    # |sin| falls below one half at 150 - 100/6 ms: 33.3 ms after the peak
    assert m.shear_fall_after_recliner_peak_ms == pytest.approx(100 / 3, abs=0.3)


def test_contact_mechanism_shear_before_rotation():
    # the shear peaks early in contact and is gone when the recliner peaks: no fall to time
    ts = {"time_s": T, "hr_force_n": 100 * _half_sine(0.05, 0.2), "upper_neck_fx_n": -80 * _half_sine(0.05, 0.09),
          "seatback_rot_deg": 10 * _half_sine(0.05, 0.25)}
    m = contact_mechanism(ts, DT)
    assert m.shear_peak_ms == pytest.approx(70, abs=0.3)
    assert m.recliner_peak_ms == pytest.approx(150, abs=0.2)
    assert m.shear_at_recliner_peak < 0.01
    assert m.shear_fall_after_recliner_peak_ms is None


def test_contact_mechanism_without_contact():
    ts = {"time_s": T, "hr_force_n": 0 * T, "upper_neck_fx_n": T, "seatback_rot_deg": _half_sine(0.0, 0.2)}
    m = contact_mechanism(ts, DT)
    assert m.contact_start_ms is None and m.shear_recliner_r is None
    assert m.recliner_peak_ms == pytest.approx(100, abs=0.2)


def test_controller_mechanism_constructed():
    # seat-pan slides from 50 ms (x = 10 (t - 0.05) m/s ramp) to its peak at 150 ms, then back
    x = np.where(T < 0.05, 0.0, np.where(T < 0.15, 1.0 * (T - 0.05), 0.1 - 1.0 * (T - 0.15)))
    v_floor = 50.0 * T                                   # floor at 50 m/s^2
    v_d = np.where(T < 0.10, v_floor, v_floor - 0.5)     # held at the floor until 100 ms
    v = v_d - 0.2                                        # constant tracking error
    rot = np.radians(100.0 * T)                          # 100 deg/s: theta_i (deg) crossed at theta_i x 10 ms
    sled = np.where(T < 0.06, 50.0, 0.0)
    params = {**{f"control.theta{i}": math.radians(th) for i, th in enumerate((5, 5.5, 6, 6.5, 7), 1)},
              **{f"control.a{i}": a for i, a in enumerate((72, 54, 36, 18, -10), 1)},
              "control.start_stroke": 0.002}
    m_te = 20 + 0.01 * np.arange(T.size)
    ts = {"time_s": T, "seatpan_x_m": x, "seatpan_v_desired_m_s": v_d, "seatpan_v_m_s": v,
          "seatback_rot_deg": np.degrees(rot), "sled_ax_m_s2": sled, "effective_mass_kg": m_te,
          "seatback_force_n": 3 * m_te}
    c = controller_mechanism(ts, v_floor, params)
    assert [cr.crossed_ms for cr in c.crossings] == pytest.approx([50.1, 55.1, 60.1, 65.1, 70.1], abs=0.11)
    # at 50 and 55 ms the floor pulls at 50 m/s^2: a_1 = 72 and a_2 = 54 exceed it (no slowing); later 0
    assert [cr.a_i_acts for cr in c.crossings] == [False, False, False, False, True]
    assert c.slide_start_ms == pytest.approx(52.1, abs=0.11)   # 2 mm at 1 m/s after 50 ms
    assert c.slide_end_ms == pytest.approx(150, abs=0.11)
    assert c.held_fraction == pytest.approx((100 - 52.1) / (150 - 52.1), abs=2e-3)
    assert c.tracking_error_mean_m_s == pytest.approx(0.2, abs=1e-9)
    assert c.tracking_error_peak_m_s == pytest.approx(0.2, abs=1e-9)
    assert c.m_te_load_r == pytest.approx(1.0, abs=1e-9)


def test_mechanisms_command(tmp_path):
    from seattune.cli import cli

    res = CliRunner().invoke(cli, ["mechanisms", "--pulses", "SN16", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    lines = (tmp_path / "mechanisms.csv").read_text().splitlines()
    assert len(lines) == 3 and lines[0].startswith("pulse,seat,contact_start_ms")
    assert "SN16" in res.output and (tmp_path / "mechanisms.json").is_file()
