"""Spectra of simulated free rocks and the predicted mode frequencies."""

import numpy as np
import pytest

import rattlejax as rj


@pytest.fixture(scope="module")
def free_rock(paper1):
    # small amplitude: the linear prediction must hold; 20 s gives 0.05 Hz bins
    sol = rj.simulate(rj.Model(paper1), rj.upright_state((0.002, 0.002)), 20.0, n_save=4001, rtol=1e-9, atol=1e-12)
    return sol


def test_sinusoid_amplitude_and_frequency():
    ts = np.arange(2000) * 0.01  # 20 s at 100 Hz, bins 0.05 Hz
    x = 0.3 * np.sin(2 * np.pi * 3.0 * ts) + 0.1 * np.cos(2 * np.pi * 7.2 * ts) + 5.0
    s = rj.amplitude_spectrum(ts, x)
    assert abs(float(s.bin_hz) - 0.05) < 1e-12
    p = rj.find_peaks(s, 2)
    np.testing.assert_allclose(p.freqs_hz, [3.0, 7.2], atol=1e-3)
    np.testing.assert_allclose(p.amplitude, [0.3, 0.1], rtol=1e-3)  # on-bin: exact scaling
    assert float(s.amplitude[0]) < 1e-12  # the mean (5.0) is removed
    np.testing.assert_allclose(np.asarray(s.freqs_hz)[p.bins], [3.0, 7.2], atol=1e-12)  # bin m at m / (N dt)
    # the same line through a rectangular window: same height on-bin (normalised by sum w)
    r = rj.find_peaks(rj.amplitude_spectrum(ts, x, window="rect"), 2)
    np.testing.assert_allclose(r.amplitude, [0.3, 0.1], rtol=1e-9)


@pytest.mark.parametrize("frac", [0.23, 0.5, -0.37])
def test_off_bin_peak_interpolation(frac):
    """Between bins the log-parabola recovers the frequency to a few % of a bin (the raw bin
    is up to half a bin off), and the Hann scalloping loss is at most 15% (docs/linear_analysis.md)."""
    ts = np.arange(2000) * 0.01  # bins 0.05 Hz
    f0 = 3.0 + frac * 0.05
    s = rj.amplitude_spectrum(ts, 0.3 * np.sin(2 * np.pi * f0 * ts + 0.4))
    p = rj.find_peaks(s, 1)
    assert abs(p.freqs_hz[0] - f0) < 0.03 * 0.05
    assert abs(np.asarray(s.freqs_hz)[p.bins[0]] - f0) == pytest.approx(
        abs(frac) * 0.05 if abs(frac) <= 0.5 else 0, abs=1e-9
    )
    assert 0.3 * 0.84 < p.amplitude[0] <= 0.3 * (1 + 1e-9)
    if frac == 0.5:
        assert p.amplitude[0] == pytest.approx(0.255, abs=1e-3)  # the worst case, as documented


def test_peak_selection_options():
    ts = np.arange(2000) * 0.01  # bins 0.05 Hz
    x = 1.0 * np.sin(2 * np.pi * 0.5 * ts) + 0.3 * np.sin(2 * np.pi * 3.0 * ts) + 0.2 * np.sin(2 * np.pi * 3.2 * ts)
    s = rj.amplitude_spectrum(ts, x)
    assert rj.find_peaks(s, 1).freqs_hz[0] == pytest.approx(0.5, abs=1e-3)
    assert rj.find_peaks(s, 1, fmin_hz=1.0).freqs_hz[0] == pytest.approx(3.0, abs=2e-3)
    # 3.2 Hz is 4 bins from 3.0 Hz: kept by the default 3-bin separation, dropped by a wider one
    np.testing.assert_allclose(rj.find_peaks(s, 3).freqs_hz, [0.5, 3.0, 3.2], atol=2e-3)
    np.testing.assert_allclose(rj.find_peaks(s, 3, min_separation_hz=0.25).freqs_hz, [0.5, 3.0], atol=2e-3)
    assert len(rj.find_peaks(s, 3, min_rel_height=0.5).freqs_hz) == 1
    # default separation 3 bins: two on-bin lines 2 bins apart (distinct maxima through a
    # rectangular window) give one peak; with a 1-bin separation both
    y = 0.3 * np.sin(2 * np.pi * 3.0 * ts) + 0.2 * np.sin(2 * np.pi * 3.1 * ts)
    r = rj.amplitude_spectrum(ts, y, window="rect")
    np.testing.assert_allclose(rj.find_peaks(r, 2).freqs_hz, [3.0], atol=1e-3)
    np.testing.assert_allclose(rj.find_peaks(r, 2, min_separation_hz=0.05).freqs_hz, [3.0, 3.1], atol=1e-3)


@pytest.mark.parametrize("pad", [2, 4])
def test_pad_factor_interpolates_between_the_unpadded_bins(pad):
    """Zero-padding to pad * N samples gives pad * N / 2 + 1 bins spaced 1 / (pad N dt); every
    unpadded bin reappears unchanged (the same transform sampled more finely), so an on-bin
    line keeps its height."""
    n, dt = 2000, 0.01  # 20 s at 100 Hz, unpadded bins 0.05 Hz
    ts = np.arange(n) * dt
    x = 0.3 * np.sin(2 * np.pi * 3.0 * ts) + 0.1 * np.cos(2 * np.pi * 7.2 * ts) + 5.0
    s1 = rj.amplitude_spectrum(ts, x)
    sp = rj.amplitude_spectrum(ts, x, pad_factor=pad)
    f = np.asarray(sp.freqs_hz)
    assert f.shape == (pad * n // 2 + 1,) and np.shape(sp.amplitude) == f.shape
    np.testing.assert_allclose(np.diff(f), 1 / (pad * n * dt), rtol=1e-9)
    np.testing.assert_allclose(f[::pad], np.asarray(s1.freqs_hz), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(sp.amplitude)[::pad], np.asarray(s1.amplitude), rtol=0, atol=1e-12)
    p = rj.find_peaks(sp, 2)
    np.testing.assert_allclose(p.freqs_hz, [3.0, 7.2], atol=1e-3)
    np.testing.assert_allclose(p.amplitude, [0.3, 0.1], rtol=1e-3)
    np.testing.assert_allclose(f[p.bins], [3.0, 7.2], atol=1e-12)  # the peak bins are the on-bin ones
    # between two unpadded bins the padded spectrum carries values the unpadded one does not have
    mid = np.asarray(sp.amplitude)[pad // 2 :: pad][: s1.amplitude.shape[-1] - 1]
    assert np.max(np.abs(mid - np.asarray(s1.amplitude)[:-1])) > 1e-3


def test_spectrum_bad_input():
    with pytest.raises(ValueError, match="uniformly"):
        rj.amplitude_spectrum(np.array([0, 1, 2, 4, 5, 6, 7, 8.0]), np.zeros(8))
    with pytest.raises(ValueError, match="window"):
        rj.amplitude_spectrum(np.arange(16.0), np.zeros(16), window="kaiser")
    with pytest.raises(ValueError, match="samples"):
        rj.amplitude_spectrum(np.arange(16.0), np.zeros(15))


def test_free_rock_peaks_at_predicted_frequencies(free_rock, paper1):
    f_c, f_u = (float(f) for f in rj.mode_frequencies(paper1))
    s = rj.rate_spectra(free_rock)
    bin_hz = float(s.bin_hz)
    roll = rj.find_peaks(rj.Spectrum(s.freqs_hz, s.amplitude[0], s.bin_hz), 2)
    pitch = rj.find_peaks(rj.Spectrum(s.freqs_hz, s.amplitude[1], s.bin_hz), 1)
    # dominant peak of the pitch rate: the coupled mode; the roll rate shows both
    assert abs(pitch.freqs_hz[0] - f_c) < bin_hz
    assert abs(np.asarray(s.freqs_hz)[pitch.bins[0]] - f_c) <= bin_hz  # the raw bin too
    got = sorted(roll.freqs_hz)
    assert abs(got[0] - f_u) < bin_hz and abs(got[1] - f_c) < bin_hz
    # the uncoupled mode is not a harmonic artefact: it is far from f_c/k for small k
    assert all(abs(f_u - f_c / k) > 3 * bin_hz for k in range(2, 6))


def test_peaks_exactly_the_separation_apart_are_both_kept():
    """Two maxima exactly `min_separation_hz` apart are not closer than it: both are kept,
    whatever the rounding of the bin frequencies (they were dropped at 3 bins of 0.1 Hz)."""
    amp = np.zeros(64)
    amp[[12, 15]] = [2.0, 1.0]
    f = np.arange(64) * 0.1
    s = rj.Spectrum(f, amp, 0.1)
    assert abs(f[15] - f[12]) < 3 * 0.1  # the rounding that dropped the second peak
    np.testing.assert_array_equal(rj.find_peaks(s, 2).bins, [12, 15])
    np.testing.assert_array_equal(rj.find_peaks(s, 2, min_separation_hz=0.31).bins, [12])
