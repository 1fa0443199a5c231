"""SAE J211-1 CFC filter: pure tones, zero phase, padding, and the J211 response corridor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from seattune.criteria.filters import (CORRIDOR_CLASSES, cfc_filter, cfc_response_db,
                                       j211_corridor, pad_samples)
from seattune.errors import InputError

DT = 1e-4  # 10 kHz


def tone_response(freq: float, dt: float, cfc: float, duration: float = 0.4) -> tuple[float, float]:
    """Gain (dB) and phase (rad) of the filter on a pure tone, fitted over the middle half."""
    t = np.arange(int(round(duration / dt))) * dt
    x = np.sin(2 * np.pi * freq * t)
    y = cfc_filter(x, dt, cfc)
    mid = slice(t.size // 4, 3 * t.size // 4)
    basis = np.column_stack([np.sin(2 * np.pi * freq * t[mid]), np.cos(2 * np.pi * freq * t[mid])])
    (a, b), *_ = np.linalg.lstsq(basis, y[mid], rcond=None)
    return 20 * math.log10(math.hypot(a, b)), math.atan2(b, a)


def test_10hz_passes_cfc60_unchanged():
    gain, phase = tone_response(10.0, DT, 60)
    assert abs(gain) < 0.01
    assert abs(phase) < 1e-6


def test_100hz_is_minus_3db_on_cfc60():
    gain, _ = tone_response(100.0, DT, 60)
    assert gain == pytest.approx(-3.0, abs=0.05)


@pytest.mark.parametrize("freq, at_most_db", [(300.0, -25.0), (500.0, -45.0), (1000.0, -70.0)])
def test_high_tones_strongly_attenuated(freq, at_most_db):
    gain, _ = tone_response(freq, DT, 60)
    assert gain < at_most_db


@pytest.mark.parametrize("freq", [5.0, 30.0, 60.0, 100.0, 200.0])
def test_zero_phase_no_shift(freq):
    t = np.arange(4000) * DT
    x = np.sin(2 * np.pi * freq * t)
    y = cfc_filter(x, DT, 60)
    g = 10 ** (cfc_response_db([freq], DT, 60)[0] / 20)
    mid = slice(1000, 3000)
    # the output is the input scaled by the gain, not shifted: peaks stay where they were
    assert np.max(np.abs(y[mid] - g * x[mid])) < 1e-6


@pytest.mark.parametrize("freq", [20.0, 60.0, 100.0, 150.0, 400.0])
def test_measured_tone_gain_matches_exact_response(freq):
    gain, _ = tone_response(freq, DT, 60)
    assert gain == pytest.approx(cfc_response_db([freq], DT, 60)[0], abs=1e-3)


def test_padding_leaves_constants_and_ramps_unchanged():
    t = np.arange(3000) * DT
    for x in (np.full(t.size, 7.5), 3.0 + 50.0 * t):
        y = cfc_filter(x, DT, 60)
        assert np.max(np.abs(y - x)) < 1e-5 * max(1.0, np.max(np.abs(x)))


def test_record_shorter_than_padding():
    assert pad_samples(DT, 60) == 167  # max(10 ms, 1/CFC) = 16.7 ms at CFC 60
    assert pad_samples(DT, 1000) == 100  # 10 ms
    x = np.full(50, -2.0)
    np.testing.assert_allclose(cfc_filter(x, DT, 60), x, atol=1e-12)


def test_bad_input_rejected():
    with pytest.raises(InputError, match="sample rate"):
        cfc_filter(np.zeros(100), 1e-3, 600)  # 1 kHz is far too slow for CFC 600
    with pytest.raises(InputError, match="dt"):
        cfc_filter(np.zeros(100), -1.0, 60)
    with pytest.raises(InputError, match="non-finite"):
        cfc_filter(np.array([0.0, np.nan, 1.0]), DT, 60)


def test_corridor_corner_points_cfc60():
    f = np.array([1.0, 59.0, 60.0, 100.0, 200.0, 2000.0])
    lower, upper = j211_corridor(60, f)
    np.testing.assert_allclose(upper, [0.5, 0.5, 0.5, 0.5, -8.5, -30.0])
    np.testing.assert_allclose(lower[:5], [-0.5, -0.5, -1.0, -4.0, -28.0])
    assert lower[5] == -np.inf
    with pytest.raises(InputError, match="J211 classes"):
        j211_corridor(100, f)


@pytest.mark.parametrize("cfc", sorted(CORRIDOR_CLASSES))
def test_exact_response_inside_corridor_to_nyquist(cfc):
    dt = 1.0 / (200.0 * cfc)
    f = np.logspace(-1, math.log10(0.499 / dt), 3000)
    lower, upper = j211_corridor(cfc, f)
    r = cfc_response_db(f, dt, cfc)
    assert np.all(r <= upper) and np.all(r >= lower)


@pytest.mark.parametrize("cfc, dt", [(60, 1e-4), (600, 1.0 / 120000.0)])
def test_pure_tone_gains_inside_corridor(cfc, dt):
    freqs = cfc * np.array([0.05, 0.3, 0.7, 0.99, 1.0, 1.3, 1.66, 2.5, 4.0, 8.0])
    lower, upper = j211_corridor(cfc, freqs)
    for f, lo, up in zip(freqs, lower, upper):
        gain, phase = tone_response(f, dt, cfc, duration=max(0.1, 40.0 / f))
        assert lo <= gain <= up, (f, gain, lo, up)
        if gain > -40:
            assert abs(phase) < 1e-4


def _padded_passes(x, dt, cfc, iso=False):
    """The filter as criteria/filters.py wrote it by hand before it called scipy's filtfilt:
    odd reflection by max(10 ms, 1/CFC), forward and backward lfilter from the steady state."""
    from seattune.criteria import filters as F

    b, a, zi = F._design(float(dt), float(cfc), bool(iso))
    npad = pad_samples(dt, cfc)
    y = F._one_pass(b, a, zi, F._odd_pad(np.asarray(x, dtype=float), npad))
    y = F._one_pass(b, a, zi, y[::-1])[::-1]
    return y[npad:npad + len(x)]


@pytest.mark.parametrize("cfc", [60, 180, 600, 1000])
@pytest.mark.parametrize("dt", [1e-4, 5e-5, 1e-5])
def test_filtfilt_equals_the_hand_written_padding_bit_for_bit(cfc, dt):
    """scipy.signal.filtfilt(padtype="odd", padlen=npad) is the J211 padding and steady-state
    start exactly: zero difference, on noise, a random walk and a ramp, from one sample longer
    than the pad on (a shorter record, which filtfilt refuses, keeps the held reflection)."""
    rng = np.random.default_rng(cfc)
    npad = pad_samples(dt, cfc)
    for n in (npad + 1, npad + 2, 3 * npad, 4001):
        for x in (rng.normal(size=n), np.cumsum(rng.normal(size=n)), np.linspace(3.0, -2.0, n)):
            for iso in (False, True):
                np.testing.assert_array_equal(cfc_filter(x, dt, cfc, iso=iso), _padded_passes(x, dt, cfc, iso))
    short = rng.normal(size=npad // 2)
    np.testing.assert_array_equal(cfc_filter(short, dt, cfc), _padded_passes(short, dt, cfc))
