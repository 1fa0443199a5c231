"""The head-neck model on a prescribed T1 (model/neck.py), its rating on corridors
(simulation/corridors.py) and ``seattune validate neck``: each against something known apart
from the code (a closed-form limit, an independently written pendulum ODE, a polygon's geometry,
a published ISO/TS 18571 value)."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.integrate import solve_ivp

from seattune.cli import cli
from seattune.model import occupant as occ_mod
from seattune.simulation.corridors import assess, bounds, inside, iso18571, midline
from seattune.simulation.neck import RESPONSE_COLUMNS, NeckOptions, NeckSimulator

# a half-sine T1 pulse, 35 m/s^2 over 80 ms (the order of the Stemper 2.6 m/s pulse)
T1_T = np.linspace(0.0, 0.080, 81)
T1_A = 35.0 * np.sin(np.pi * T1_T / 0.080)

NECK = occ_mod.NECK_JOINTS
STIFF = 1.0e4   # N m/rad, the upper end of a joint's admissible k (x k_scale 50: 5e5 N m/rad)


@pytest.fixture(scope="module")
def fine_sim():
    """10 us steps: the stiff (quasi-locked) joints' zig-zag mode needs them."""
    return NeckSimulator("m50", NeckOptions(duration_s=0.100, step_s=1.0e-5))


def _locked(k: float, free: str | None = None, free_k: float = 0.1, free_c: float = 0.0) -> dict:
    """Every cervical joint at stiffness k (x k_scale 50), damped; ``free`` soft instead."""
    v = {"occupant.neck.k_scale": 50.0, "occupant.neck.c_scale": 1.0}
    for j in NECK:
        v[f"occupant.{j}.k"], v[f"occupant.{j}.k3"], v[f"occupant.{j}.c"] = k, 0.0, 5.0
    if free:
        v[f"occupant.{free}.k"], v[f"occupant.{free}.c"] = free_k, free_c
    return v


def test_rigid_chain_gives_no_head_motion_relative_to_t1(fine_sim):
    """Locked joints: the head does not move relative to T1. A stiffness can only approach
    locking; the relative motion is then the static compliance's, so it is tiny and halves when
    the stiffness doubles (-> 0 as k -> infinity)."""
    r1 = fine_sim.run(T1_T, T1_A, _locked(STIFF / 2))
    r2 = fine_sim.run(T1_T, T1_A, _locked(STIFF))
    for name, tol in (("head_t1_angle_deg", 0.05), ("head_t1_retraction_mm", 0.2)):
        p1, p2 = np.max(np.abs(r1[name])), np.max(np.abs(r2[name]))
        assert p2 < tol, (name, p2)
        assert p1 / p2 == pytest.approx(2.0, rel=0.1), (name, p1, p2)
    # and the same pulse with the shipped neck moves the head by degrees and centimetres
    free = NeckSimulator("m50", NeckOptions(duration_s=0.100)).run(T1_T, T1_A)
    assert np.max(free["head_t1_angle_deg"]) > 5 and np.min(free["head_t1_retraction_mm"]) < -10


def _pendulum(sim: NeckSimulator, values: dict, t_eval: np.ndarray):
    """The head alone as a pendulum about OC on T1's accelerating base, written from scratch:
    J th'' = m a(t) r_z(th) - m g r_x(th) + m g r_x(0) - k th - k3 th^3 - c th'
    (r the OC -> head-CoG vector turned by th, counter-clockwise = extension; J = I + m |r|^2;
    the last gravity term the design-posture pre-load)."""
    pset = sim.parameters(values)
    occ = occ_mod.load_occupant("m50")
    oc, cog = occ.posture["OC"], occ.posture["head_cog"]
    r0 = np.array([cog[0] - oc[0], cog[1] - oc[1]])
    m, inertia, g = pset["occupant.head.mass"], pset["occupant.head.inertia"], pset["occupant.gravity"]
    ks, cs = pset["occupant.neck.k_scale"], pset["occupant.neck.c_scale"]
    k, k3, c = ks * pset["occupant.OCC1.k"], ks * pset["occupant.OCC1.k3"], cs * pset["occupant.OCC1.c"]
    J = inertia + m * r0 @ r0

    def r(th):
        return np.array([math.cos(th) * r0[0] - math.sin(th) * r0[1], math.sin(th) * r0[0] + math.cos(th) * r0[1]])

    def f(t, y):
        th, om = y
        a = np.interp(t, T1_T, T1_A, left=0.0, right=0.0)
        rv = r(th)
        return [om, (m * a * rv[1] - m * g * rv[0] + m * g * r0[0] - k * th - k3 * th ** 3 - c * om) / J]

    sol = solve_ivp(f, (0, t_eval[-1]), [0.0, 0.0], t_eval=t_eval, rtol=1e-10, atol=1e-12, max_step=1e-4)
    th = sol.y[0]
    dx = np.array([r(v)[0] for v in th]) - r0[0]
    return np.degrees(th), 1000 * dx


@pytest.mark.parametrize("free_k, free_c", [(0.1, 0.0), (0.1, 0.004)])
def test_one_joint_chain_matches_the_pendulum_on_an_accelerating_base(fine_sim, free_k, free_c):
    """Every joint but OC/C1 locked (stiff): the head swings about OC as the independently
    integrated nonlinear pendulum (solve_ivp) does, angle and retraction."""
    values = _locked(STIFF, "OCC1", free_k, free_c)
    r = fine_sim.run(T1_T, T1_A, values)
    th, dx = _pendulum(fine_sim, values, r["time_s"])
    assert np.max(np.abs(th)) > 10  # a large swing, so the nonlinear terms count
    assert np.max(np.abs(r["head_t1_angle_deg"] - th)) < 0.01 * np.max(np.abs(th))
    assert np.max(np.abs(r["head_t1_retraction_mm"] - dx)) < 0.01 * np.max(np.abs(dx)) + 0.05
    assert np.max(np.abs(r["occ1_deg"] - r["head_t1_angle_deg"])) < 0.01 * np.max(np.abs(th))


def test_design_posture_is_an_equilibrium_under_gravity():
    """No pulse: nothing moves (the pre-load cancels gravity at T0, as in the seat model)."""
    r = NeckSimulator("m50", NeckOptions(duration_s=0.05)).run(T1_T, 0 * T1_A)
    assert np.max(np.abs(r["head_t1_angle_deg"])) < 1e-9


def test_joint_law_is_the_documented_one():
    """occupant.joint_torque: -(k th + k3 th^3) - c om, the neck's k, k3 x k_scale, c x c_scale."""
    p = {"occupant.neck.k_scale": 2.0, "occupant.neck.c_scale": 3.0, "occupant.C3C4.k": 10.0,
         "occupant.C3C4.k3": 40.0, "occupant.C3C4.c": 0.5, "occupant.L5S1.k": 10.0, "occupant.L5S1.k3": 40.0,
         "occupant.L5S1.c": 0.5}
    assert occ_mod.joint_torque(p, "C3C4", 0.1, 2.0) == pytest.approx(-2 * (1.0 + 0.04) - 1.5 * 2.0)
    assert occ_mod.joint_torque(p, "L5S1", 0.1, 2.0) == pytest.approx(-(1.0 + 0.04) - 0.5 * 2.0)


# ----------------------------------------------------------------- corridors

TRAPEZOID = np.array([[0.0, 1.0], [0.1, 3.0], [0.1, -1.0], [0.0, -1.0]])  # upper forward, lower back


def test_corridor_bounds_and_midline_of_a_known_polygon():
    lo, hi = bounds(TRAPEZOID, np.array([0.0, 0.05, 0.1, 0.2]))
    assert lo[:3] == pytest.approx([-1, -1, -1]) and hi[:3] == pytest.approx([1, 2, 3])
    assert math.isnan(lo[3]) and math.isnan(hi[3])
    assert midline(TRAPEZOID, np.array([0.05]))[0] == pytest.approx(0.5)
    assert list(inside(TRAPEZOID, np.array([0.05, 0.05, 0.05]), np.array([0.0, 2.5, -1.5]))) == [True, False, False]


def test_fraction_inside_and_peak_band():
    t = np.arange(0.0, 0.1 + 1e-12, 1e-4)
    y = np.where(t < 0.05, 0.0, 5.0)   # inside for the first half, above the corridor after
    a = assess(TRAPEZOID, t, y, window=(0.0, 0.1))
    assert a["fraction_inside"] == pytest.approx(0.5, abs=0.01)
    assert a["peak"] == 5.0 and a["peak_band"] == pytest.approx([-1.0, 3.0]) and not a["peak_inside"]
    a = assess(TRAPEZOID, t, 10 * t, window=(0.001, 0.099))  # inside, off the polygon's end edges
    assert a["fraction_inside"] == 1.0 and a["peak_inside"]


def test_iso18571_known_ratings():
    """Identical curves rate 1; a curve wholly outside the outer corridor (50 % of the reference's
    peak) has corridor score 0; the implementation's published example (sin x 1.3) rates 0.713."""
    t = np.arange(0.0, 0.150, 1e-4)
    ref = np.sin(20 * t)
    assert iso18571(t, ref, ref)["overall"] == pytest.approx(1.0)
    assert iso18571(t, ref, ref + 2.0)["corridor"] == pytest.approx(0.0)
    assert iso18571(t, ref, 1.3 * ref)["overall"] == pytest.approx(0.713, abs=5e-4)


# ----------------------------------------------------------------- command line

def _write_t1(path, rows, header="time_s,t1_ax_m_s2"):
    path.write_text(header + "\n" + "\n".join(f"{a},{b}" for a, b in rows) + "\n")
    return path


def test_cli_writes_response_rating_and_figure(tmp_path):
    t1 = _write_t1(tmp_path / "t1.csv", zip(T1_T, T1_A))
    corr = tmp_path / "corr.json"
    corr.write_text(json.dumps({"head_t1_angle_deg": [[0, 2], [0.13, 70], [0.13, -5], [0, -2]],
                                "head_t1_retraction_mm": [[0, 5], [0.13, 5], [0.13, -150], [0, -5]]}))
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["validate", "neck", "--t1-accel", str(t1), "--out", str(out),
                                   "--corridors", str(corr)])
    assert res.exit_code == 0, res.output
    with open(out / "response.csv") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == RESPONSE_COLUMNS
    assert rows[0][:8] == ["time_s", "head_t1_angle_deg", "head_t1_retraction_mm", "c2c3_deg", "c3c4_deg",
                           "c4c5_deg", "c5c6_deg", "c6c7_deg"]
    assert float(rows[1][0]) == 0.0 and float(rows[2][0]) == pytest.approx(1e-4)
    rating = json.loads((out / "rating.json").read_text())
    assert set(rating["channels"]) == {"head_t1_angle_deg", "head_t1_retraction_mm"}
    assert rating["muscles"] is False and "iso18571" in rating["channels"]["head_t1_angle_deg"]
    assert (out / "response.png").stat().st_size > 0
    assert "head_t1_angle_deg" in res.output and "ISO" in res.output


def test_cli_muscles_on_changes_the_response(tmp_path):
    """--muscles on uses the occupant's muscle law (active after the 70 ms reflex delay)."""
    t1 = _write_t1(tmp_path / "t1.csv", zip(T1_T, T1_A))
    out = {}
    for m in ("off", "on"):
        res = CliRunner().invoke(cli, ["validate", "neck", "--t1-accel", str(t1), "--out", str(tmp_path / m),
                                       "--muscles", m])
        assert res.exit_code == 0, res.output
        out[m] = np.loadtxt(tmp_path / m / "response.csv", delimiter=",", skiprows=1)
    t = out["on"][:, 0]
    early, late = t < 0.070, t > 0.100
    assert np.array_equal(out["on"][early, 1], out["off"][early, 1])
    assert np.max(np.abs(out["on"][late, 1] - out["off"][late, 1])) > 1e-3


@pytest.mark.parametrize("content, expect", [
    ("time_s,ax\n0,0\n0.1,1\n", "missing column(s) t1_ax_m_s2"),
    ("time_s,t1_ax_m_s2\n0,0\n0.2,1\n0.1,2\n", "expected strictly increasing times"),
    ("time_s,t1_ax_m_s2\n0,0\n0.1,abc\n", "expected numbers"),
])
def test_cli_bad_t1_file_is_a_one_line_error(tmp_path, content, expect):
    bad = tmp_path / "bad.csv"
    bad.write_text(content)
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["validate", "neck", "--t1-accel", str(bad), "--out", str(out)])
    assert res.exit_code == 2, res.output
    error = [line for line in res.output.splitlines() if line.startswith("Error")]
    assert len(error) == 1 and expect in error[0] and "bad.csv" in error[0]
    assert not out.exists()  # nothing half-written


def test_cli_bad_corridor_file_is_a_one_line_error(tmp_path):
    t1 = _write_t1(tmp_path / "t1.csv", zip(T1_T, T1_A))
    corr = tmp_path / "corr.json"
    corr.write_text(json.dumps({"head_t1_angle_deg": [[0, 1], [0.1]]}))
    res = CliRunner().invoke(cli, ["validate", "neck", "--t1-accel", str(t1), "--out", str(tmp_path / "o"),
                                   "--corridors", str(corr)])
    assert res.exit_code == 2 and "head_t1_angle_deg" in res.output and "corr.json" in res.output


def test_cli_params_file_sets_the_neck_and_names_an_unknown_key(tmp_path):
    """--params: the occupant.* values apply (a softer neck moves the head further), another
    model parameter (a whole-model file) is left out, an unknown name is a one-line error."""
    t1 = _write_t1(tmp_path / "t1.csv", zip(T1_T, T1_A))
    soft = tmp_path / "soft.toml"
    soft.write_text('"occupant.neck.k_scale" = 2.0\n"seat.kelvin.k" = 2000.0\n')
    peaks = {}
    for name, extra in (("default", []), ("soft", ["--params", str(soft)])):
        res = CliRunner().invoke(cli, ["validate", "neck", "--t1-accel", str(t1), "--out", str(tmp_path / name), *extra])
        assert res.exit_code == 0, res.output
        peaks[name] = np.max(np.loadtxt(tmp_path / name / "response.csv", delimiter=",", skiprows=1)[:, 1])
    assert peaks["soft"] > 1.5 * peaks["default"]
    bad = tmp_path / "bad.toml"
    bad.write_text('"occupant.neck.k_scal" = 2.0\n')
    res = CliRunner().invoke(cli, ["validate", "neck", "--t1-accel", str(t1), "--out", str(tmp_path / "b"),
                                   "--params", str(bad)])
    assert res.exit_code == 2 and "occupant.neck.k_scal" in res.output and "bad.toml" in res.output


def test_fit_recovers_the_neck_that_made_the_corridors():
    """Corridors built around the response of a known neck (+-20 % of each channel's peak about
    it): the fit, started elsewhere, comes back to that neck (its mid-line term is least there)."""
    from seattune.simulation.neck_fit import SEGMENTS, fit

    sim = NeckSimulator("m50", NeckOptions())
    truth = {"occupant.neck.k_scale": 3.0, "occupant.neck.c_scale": 10.0}
    r = sim.run(T1_T, T1_A, truth)
    sel = r["time_s"] <= 0.130
    corridors = {}
    for name in ("head_t1_angle_deg", "head_t1_retraction_mm", *SEGMENTS):
        t, y = r["time_s"][sel][::20], r[name][sel][::20]
        w = 0.2 * np.max(np.abs(y))
        corridors[name] = np.vstack([np.column_stack([t, y + w]), np.column_stack([t, y - w])[::-1]])
    result = fit(sim, (T1_T, T1_A), corridors, start={"k_scale": 6.0, "c_scale": 20.0})
    f = result["factors"]
    assert f["k_scale"] == pytest.approx(3.0, rel=0.05) and f["c_scale"] == pytest.approx(10.0, rel=0.1)
    for k in ("upper_k", "lower_k", "c7t1_k"):
        assert f[k] == pytest.approx(1.0, rel=0.1), (k, f)
