"""Non-sinusoidal platform excitations: tones, periodic waves, random vibration, CSV records."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import rattlejax as rj

try:  # the integration entry point's default step bound
    from rattlejax._integrate import default_dtmax as _default_dtmax
except ImportError:
    from rattlejax._simulate import _default_dtmax


def _run(body, base, t1=3.0, n_save=31):
    return rj.simulate(rj.Model(body, base), rj.upright_state(), t1, n_save=n_save, rtol=1e-9, atol=1e-11)


def test_single_tone_is_sinusoid_exactly(paper1):
    sin = rj.Sinusoid(3.0, 19.0, 0.3)
    tone = rj.MultiTone(3.0, 19.0, 0.3)
    ts = np.linspace(0, 1, 101)
    assert np.array_equal(np.asarray(jax.vmap(tone.accel)(ts)), np.asarray(jax.vmap(sin.accel)(ts)))
    assert float(tone.peak_accel()) == float(sin.peak_accel())
    assert _default_dtmax(tone) == _default_dtmax(sin)
    a, b = _run(paper1, sin), _run(paper1, tone)
    np.testing.assert_array_equal(np.asarray(a.ys), np.asarray(b.ys))
    assert float(a.spin[-1]) > 1.0  # the run actually spun up (19 Hz is near resonance)


def test_multitone_superposition_and_bounds():
    mt = rj.MultiTone([1.0, 0.5], [10.0, 23.0], [0.0, 1.0])
    t = jnp.linspace(0, 2, 501)
    ref = np.cos(2 * np.pi * 10 * t) + 0.5 * np.cos(2 * np.pi * 23 * t + 1.0)
    np.testing.assert_allclose(jax.vmap(mt.accel)(t), ref, atol=1e-14)
    assert float(mt.peak_accel()) == 1.5
    assert np.isclose(float(mt.rms), np.sqrt((1 + 0.25) / 2))
    assert _default_dtmax(mt) == pytest.approx(0.1 / 23)
    with pytest.raises(ValueError, match="freq_hz"):
        rj.MultiTone([1.0], [-2.0])
    with pytest.raises(ValueError, match="same length"):
        rj.MultiTone([1.0, 2.0], [3.0])


def test_square_wave_shape_and_peak():
    sq = rj.PeriodicWave.square(2.0, 5.0, 41, sigma=False)
    t = np.linspace(0, 0.2, 4001, endpoint=False)
    a = np.asarray(jax.vmap(sq.accel)(t))
    # Fourier series of sign(cos x) * (pi A / 4): mid-plateau values
    x = 2 * np.pi * 5 * t
    plateau = np.abs(np.cos(x)) > 0.5
    np.testing.assert_allclose(a[plateau], np.pi * 2.0 / 4 * np.sign(np.cos(x[plateau])), atol=0.06)
    # peak bound is a bound, and tight (Gibbs overshoot included)
    assert float(sq.peak_accel()) >= np.max(np.abs(a)) - 1e-12
    assert float(sq.peak_accel()) <= np.max(np.abs(a)) * 1.01
    assert _default_dtmax(sq) == pytest.approx(0.1 / (41 * 5.0))


def test_clipped_sine_matches_clipping():
    cl = rj.PeriodicWave.clipped_sine(3.0, 4.0, 2.0, n_harmonics=61)
    t = np.linspace(0, 0.25, 1001, endpoint=False)
    a = np.asarray(jax.vmap(cl.accel)(t))
    np.testing.assert_allclose(a, np.clip(3.0 * np.cos(2 * np.pi * 4 * t), -2, 2), atol=0.02)
    with pytest.raises(ValueError, match="clip"):
        rj.PeriodicWave.clipped_sine(3.0, 4.0, 4.0)


def test_random_reproducible_rms_and_spectrum():
    # non-flat PSD: rises linearly from 15 to 25 Hz
    r1 = rj.RandomVibration([15.0, 25.0], [1.0, 3.0], rms=2.0, period=16.0, seed=7)
    r2 = rj.RandomVibration([15.0, 25.0], [1.0, 3.0], rms=2.0, period=16.0, seed=7)
    r3 = rj.RandomVibration([15.0, 25.0], [1.0, 3.0], rms=2.0, period=16.0, seed=8)
    T = 16.0
    n = 2**14
    t = np.arange(n) * T / n
    a1 = np.asarray(jax.vmap(r1.accel)(t))
    assert np.array_equal(a1, np.asarray(jax.vmap(r2.accel)(t)))
    assert not np.allclose(a1, np.asarray(jax.vmap(r3.accel)(t)))
    # RMS over the period, from samples (independent of the tone formula)
    assert np.sqrt(np.mean(a1**2)) == pytest.approx(2.0, rel=1e-10)
    # one-sided PSD from the FFT of one period: S(f_k) = 2 |X_k|^2 T / n^2
    X = np.fft.rfft(a1)
    f = np.fft.rfftfreq(n, T / n)
    S = 2 * np.abs(X) ** 2 * T / n**2
    inband = (f >= 15) & (f <= 25)
    assert np.sum(S[~inband]) < 1e-20  # band-limited
    # shape: S proportional to the requested PSD 1 + 2 (f - 15)/10
    shape = 1 + 2 * (f[inband] - 15) / 10
    ratio = S[inband] / shape
    np.testing.assert_allclose(ratio, ratio.mean(), rtol=1e-8)
    # level: integral of S over the band = rms^2
    assert np.sum(S[inband]) / T == pytest.approx(4.0, rel=1e-10)
    # peak bound really bounds
    assert float(r1.peak_accel()) >= np.max(np.abs(a1))
    assert float(r1.peak_accel()) < 1.01 * np.max(np.abs(a1)) + 0.05


def test_random_bad_input():
    with pytest.raises(ValueError, match="strictly increasing"):
        rj.RandomVibration([20.0, 10.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="psd"):
        rj.RandomVibration([10.0, 20.0], [1.0, -1.0])
    with pytest.raises(ValueError, match="rms"):
        rj.RandomVibration.flat(-1.0, 10, 20)
    with pytest.raises(ValueError, match="holds no tone"):
        rj.RandomVibration([10.1, 10.2], [1.0, 1.0], period=4.0)
    with pytest.raises(ValueError, match="more than 100000"):
        rj.RandomVibration.flat(1.0, 1.0, 1e5)  # 6.4 million tones at the default 64 s period
    with pytest.raises(TypeError, match="seed must be an int"):
        rj.RandomVibration.flat(1.0, 10.0, 20.0, seed=1.5)
    with pytest.raises(TypeError, match="psd must be a real number"):
        rj.RandomVibration([10.0, 20.0], ["1", "1"])
    # a Gaussian-like record of rms 3 m/s^2 has peaks beyond g: simulate refuses it
    big = rj.RandomVibration.flat(3.0, 15.0, 25.0, period=16.0, seed=0)
    assert float(big.peak_accel()) > 9.81
    with pytest.raises(ValueError, match="below g"):
        rj.simulate(rj.Model(rj.PRESETS["paper-I"], big), rj.upright_state(), 1.0)


def _write_csv(path, t, a, header="time,accel"):
    with open(path, "w") as f:
        f.write(header + "\n")
        for x, y in zip(t, a):
            f.write(f"{float(x)!r},{float(y)!r}\n")


def test_csv_sinusoid_reproduces_run(paper1, tmp_path):
    f = 19.0
    t = np.arange(0, 3.2, 1 / 1000.0)  # 1 kHz sampling, 52 samples per period
    p = tmp_path / "rec.csv"
    _write_csv(p, t, 3.0 * np.cos(2 * np.pi * f * t), header="Time [s], Accel [m/s^2]")
    rec = rj.RecordedAccel.from_csv(p, remove_mean=False)
    # interpolation accuracy of a cubic spline: ~ A (2 pi f h)^4 / 384
    h = 1e-3
    tt = np.linspace(0.01, 3.0, 3001)
    err = np.max(np.abs(np.asarray(jax.vmap(rec.accel)(tt)) - 3.0 * np.cos(2 * np.pi * f * tt)))
    bound = 3.0 * (2 * np.pi * f * h) ** 4 * 5 / 384
    assert err < bound
    # ... and near the ends of the record (first/last 10 ms) within a few times that: the
    # not-a-knot end condition; a natural spline (a'' = 0 at the ends) errs by 2e-3 there
    te = np.concatenate([np.linspace(0.0, 0.01, 1001), np.linspace(t[-1] - 0.01, t[-1], 1001)])
    err_end = np.max(np.abs(np.asarray(jax.vmap(rec.accel)(te)) - 3.0 * np.cos(2 * np.pi * f * te)))
    assert err_end < 4 * bound
    assert abs(float(rec.peak_accel()) - 3.0) < bound
    assert f <= float(rec.max_freq_hz) <= f + 3.0
    a = _run(paper1, rj.Sinusoid(3.0, f))
    b = _run(paper1, rec)
    # spin at 3 s agrees to the forcing error (2e-5 relative) times the sensitivity
    np.testing.assert_allclose(np.asarray(b.spin), np.asarray(a.spin), atol=1e-3)
    assert float(a.spin[-1]) > 1.0


def test_csv_periodic_and_outside():
    t = np.linspace(0, 1, 401)
    rec = rj.RecordedAccel(t, np.cos(2 * np.pi * 3 * t), periodic=True)
    assert float(rec.accel(1.3)) == pytest.approx(float(rec.accel(0.3)), abs=1e-12)
    rec0 = rj.RecordedAccel(t, np.cos(2 * np.pi * 3 * t))
    assert float(rec0.accel(1.5)) == 0.0 and float(rec0.accel(-0.1)) == 0.0


def test_csv_bad_input(tmp_path):
    p = tmp_path / "bad.csv"
    _write_csv(p, [0.0, 0.1, 0.05, 0.3, 0.4], [0, 1, 0, 1, 0])
    with pytest.raises(ValueError, match="strictly increasing"):
        rj.RecordedAccel.from_csv(p)
    p2 = tmp_path / "cols.csv"
    _write_csv(p2, [0.0, 0.1, 0.2, 0.3], [0, 1, 0, 1], header="t,acceleration")
    with pytest.raises(ValueError, match="no column 'time'"):
        rj.RecordedAccel.from_csv(p2)
    rec = rj.RecordedAccel.from_csv(p2, time_column="t", accel_column="acceleration")
    assert rec.knots.shape == (4,)
    p3 = tmp_path / "text.csv"
    p3.write_text("time,accel\n0,1\n0.1,abc\n")
    with pytest.raises(ValueError, match="line 3"):
        rj.RecordedAccel.from_csv(p3)
    with pytest.raises(ValueError, match="does not exist"):
        rj.RecordedAccel.from_csv(tmp_path / "missing.csv")
    with pytest.raises(ValueError, match="at least 4"):
        rj.RecordedAccel([0, 1, 2], [0, 1, 0])


def test_example_csv_in_docs():
    """docs/data/example_accel.csv (used by docs/applications.md): 19 Hz + 38 Hz, 1 s at 500 Hz."""
    from pathlib import Path

    p = Path(__file__).resolve().parents[1] / "docs" / "data" / "example_accel.csv"
    rec = rj.RecordedAccel.from_csv(p, periodic=True)
    assert rec.knots.shape == (501,) and float(rec.duration) == pytest.approx(1.0)
    assert 2.3 < float(rec.peak_accel()) < 2.5  # 2 + 0.4 m/s^2 tones plus 0.05 noise
    assert 38.0 <= float(rec.max_freq_hz) <= 45.0
    assert float(rec.accel(1.25)) == pytest.approx(float(rec.accel(0.25)), abs=1e-12)


def test_csv_file_problems_name_the_file(tmp_path):
    """A binary file once raised UnicodeDecodeError; a NUL byte a csv.Error; NaN cells passed."""
    binary = tmp_path / "data.bin"
    binary.write_bytes(bytes(range(256)) * 4)
    for reader in (rj.read_accel_csv, rj.RecordedAccel.from_csv):
        with pytest.raises(ValueError, match=r"data\.bin' is not a text file.*not UTF-8"):
            reader(binary)
    nul = tmp_path / "nul.csv"
    nul.write_bytes(b"time,accel\n0,1\x00\n")
    with pytest.raises(ValueError, match="nul.csv"):
        rj.read_accel_csv(nul)
    with pytest.raises(ValueError, match="is a folder"):
        rj.read_accel_csv(tmp_path)
    empty = tmp_path / "empty.csv"
    empty.write_text("# only a comment\n\n")
    with pytest.raises(ValueError, match="empty.csv' is empty"):
        rj.read_accel_csv(empty)
    header_only = tmp_path / "header.csv"
    header_only.write_text("time,accel\n")
    with pytest.raises(ValueError, match="header but no data rows"):
        rj.read_accel_csv(header_only)
    nan = tmp_path / "nan.csv"
    nan.write_text("time,accel\n0,1\n0.1,nan\n")
    with pytest.raises(ValueError, match="line 3: values must be finite"):
        rj.read_accel_csv(nan)
    with pytest.raises(ValueError, match="name the same column"):
        rj.read_accel_csv(nan, time_column="time", accel_column="Time [s]")
    with pytest.raises(TypeError, match="time_column must be a column name"):
        rj.read_accel_csv(nan, time_column=0)
    with pytest.raises(TypeError, match="path must be a file name"):
        rj.read_accel_csv(3.5)


def test_csv_line_numbers_count_comments_and_a_byte_order_mark(tmp_path):
    """Errors point at the line of the file, comments and blank lines included; an Excel BOM is fine."""
    p = tmp_path / "c.csv"
    p.write_bytes("\ufefftime,accel\n# calibrated\n\n0,1\n0.1,x\n".encode("utf-8"))
    with pytest.raises(ValueError, match="line 5: cannot read a number"):
        rj.read_accel_csv(p)
    p.write_bytes("\ufefftime,accel\n0,1\n# pause\n0.2,1\n0.1,0\n".encode("utf-8"))
    with pytest.raises(ValueError, match="line 4 has t = 0.2 s and line 5 has t = 0.1 s"):
        rj.read_accel_csv(p)
    p.write_bytes("\ufefftime,accel\n0,1\n0.1,2\n".encode("utf-8"))
    t, a = rj.read_accel_csv(p)
    np.testing.assert_array_equal(t, [0.0, 0.1])


def test_waveform_constructors_refuse_bad_types():
    with pytest.raises(TypeError, match="freq_hz must be a real number"):
        rj.MultiTone([1.0], ["19"])
    with pytest.raises(TypeError, match="n_harmonics must be an int, got True"):
        rj.PeriodicWave.square(1.0, 5.0, True)
    with pytest.raises(ValueError, match="accel_amplitude must be non-zero"):
        rj.PeriodicWave.square(0.0, 5.0)  # once a wave of NaN amplitudes
    with pytest.raises(ValueError, match="fundamental_hz must be a single frequency"):
        rj.PeriodicWave([5.0, 6.0], [1.0])
    with pytest.raises(TypeError, match="periodic must be True or False"):
        rj.RecordedAccel(np.arange(5.0), np.zeros(5), periodic="no")
