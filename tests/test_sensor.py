"""Rattleback sensor bank: scaling law, frequency recovery, bad input."""

import numpy as np
import pytest

import rattlejax as rj
from rattlejax._sensor import (
    array_response,
    baseline_spins,
    characterise,
    design_array,
    estimate_frequency,
    from_bodies,
    read_array,
    scaled_body,
)


def test_resonance_scaling_law(paper1):
    f0 = float(rj.predicted_resonance_hz(paper1))
    arr = from_bodies([scaled_body(paper1, 3.7), scaled_body(paper1, 0.5)])  # eigen-solves of the scaled bodies
    np.testing.assert_allclose(arr.resonances_hz, f0 / np.sqrt([3.7, 0.5]), rtol=1e-10)
    arr = design_array(12.0, 30.0, 4)  # uses the similarity law
    np.testing.assert_allclose(arr.resonances_hz, np.geomspace(12.0, 30.0, 4), rtol=1e-10)
    big = arr.body(0)
    assert float(rj.predicted_resonance_hz(big)) == pytest.approx(12.0, rel=1e-10)


def test_similarity_of_spin_dynamics(paper1):
    """Body scaled by s, driven at f/sqrt(s), spins n/sqrt(s) at time T sqrt(s) (dimensional analysis)."""
    s = 2.0
    big = scaled_body(paper1, s)
    kw = dict(rtol=1e-10, atol=1e-12, n_save=5)
    a = rj.simulate(rj.Model(paper1, rj.Sinusoid(3.0, 19.0)), rj.upright_state(), 1.5, **kw)
    b = rj.simulate(rj.Model(big, rj.Sinusoid(3.0, 19.0 / np.sqrt(s))), rj.upright_state(), 1.5 * np.sqrt(s), **kw)
    assert float(a.spin[-1]) > 1.0
    np.testing.assert_allclose(np.asarray(b.spin) * np.sqrt(s), np.asarray(a.spin), rtol=1e-6, atol=1e-8)


# One bank (5 bodies, 14-28 Hz) read once at 3 s: the solves below share two compiles,
# 15 lanes (3 frequencies x 5 bodies) and 5 lanes (one base, or the platform at rest).
BAND, K, T_READ = (14.0, 28.0), 5, [3.0]
SPACING = (28.0 / 14.0) ** (1 / 4) - 1  # relative resonance spacing, 19 %


@pytest.fixture(scope="module")
def bank():
    return design_array(*BAND, K)


@pytest.fixture(scope="module")
def bank_run(bank):
    ftest = np.array([15.0, 19.5, 26.0])
    ds = array_response(bank, ftest, accel_amplitude=3.0, t_read=T_READ)
    assert ds["spin"].dims == ("freq", "body", "t_read") and ds["spin"].attrs["units"] == "rad/s"
    return bank, ftest, ds["spin"].values, ~ds["failed"].values


@pytest.fixture(scope="module")
def rest_spins(bank):
    return baseline_spins(bank, t_read=T_READ)


def test_bank_recovers_frequency_within_spacing(bank_run, rest_spins):
    arr, ftest, n, ok = bank_run
    assert ok.all()
    for q, f in enumerate(ftest):
        e = estimate_frequency(arr, n[q, :, 0], baseline=rest_spins[:, 0])
        assert e.detected
        assert abs(e.freq_hz - f) < SPACING * f, (f, e.freq_hz)
        # the fastest spinner is a neighbour of the true frequency
        assert abs(np.log(arr.resonances_hz[e.index] / f)) < np.log(1 + SPACING)


def test_estimator_parabola_bias_and_baseline(bank):
    """Synthetic spins whose log-score is an exact parabola in log f: the refinement finds its vertex."""
    f = np.asarray(bank.resonances_hz)
    for fstar in (17.3, 21.0, 19.9):
        n = 30.0 * f * np.exp(-4.0 * np.log(f / fstar) ** 2)  # score |n|/f = 30 exp(-4 log^2(f/f*))
        e = estimate_frequency(bank, n)
        assert e.detected and e.freq_hz == pytest.approx(fstar, rel=1e-10)
        assert e.index == int(np.argmin(np.abs(np.log(f / fstar))))
        np.testing.assert_allclose(e.score, np.abs(n) / f, rtol=1e-14)
        assert estimate_frequency(bank, n, bias=0.9).freq_hz == pytest.approx(0.9 * fstar, rel=1e-10)
    # best body at the band edge: no neighbour on one side, the edge resonance itself
    n = f * np.exp(-0.5 * np.log(f / 60.0) ** 2)
    e = estimate_frequency(bank, n)
    assert e.index == 4 and e.freq_hz == pytest.approx(f[4], rel=1e-12)
    # baseline: the same spins as at rest detect nothing; an absolute threshold would
    spins = np.full(K, 2.0)
    assert estimate_frequency(bank, spins).detected
    e = estimate_frequency(bank, spins + np.array([0, 0, 0.5, 0, 0]), baseline=spins)
    assert not e.detected and np.isnan(e.freq_hz)
    e = estimate_frequency(bank, spins + np.array([0, 0, 1.5, 0, 0]), baseline=spins)
    assert e.detected and e.index == 2


def test_read_array_matches_response(bank_run, rest_spins):
    arr, ftest, n, _ = bank_run
    ds = read_array(arr, rj.Sinusoid(3.0, ftest[1]), t_read=T_READ)
    spins = ds["spin"].values
    assert not ds["failed"].any()
    np.testing.assert_allclose(spins[:, 0], n[1, :, 0], rtol=1e-9, atol=1e-9)
    # the baseline (read_array, platform at rest) equals array_response at zero amplitude
    zero = array_response(arr, ftest, accel_amplitude=0.0, t_read=T_READ)
    n0 = zero["spin"].values
    assert not zero["failed"].any()
    for q in range(ftest.size):
        np.testing.assert_allclose(n0[q, :, 0], rest_spins[:, 0], rtol=1e-6, atol=1e-7)


def test_no_detection_below_threshold(bank_run):
    arr = bank_run[0]
    e = estimate_frequency(arr, np.full(arr.size, 0.1), threshold=1.0)
    assert not e.detected and np.isnan(e.freq_hz)


@pytest.fixture(scope="module")
def detection(bank):
    # n_test = 3 puts the middle test frequency, 14 sqrt(2) = 19.80 Hz, on body 2's resonance
    return characterise(*BAND, [K], accel_amplitudes=[0.3, 1.0, 3.0], t_read=T_READ, n_test=3)


def test_smallest_detected_amplitude(detection, bank, rest_spins):
    ds = detection
    f = ds.test_freq_hz.values
    assert f[1] == pytest.approx(float(bank.resonances_hz[2]), rel=1e-12)
    # why a baseline: from the paper's tilt the bodies spin at ~2 rad/s with the platform at rest
    assert float(ds.baseline_max_spin.max()) > 1.5
    assert float(ds.baseline_max_spin.max()) == pytest.approx(np.abs(rest_spins).max(), rel=1e-12)
    det = ds.detected.isel(K=0, t_read=0).values  # (amplitude, test frequency)
    assert not det[0].any(), "0.3 m/s^2 changes no spin by 1 rad/s in 3 s"
    # 1 m/s^2 is detected only on a resonance, 3 m/s^2 everywhere between resonances too
    np.testing.assert_array_equal(det[1], [False, True, False])
    assert det[2].all()
    np.testing.assert_array_equal(ds.min_detected_accel.isel(K=0, t_read=0).values, [3.0, 1.0, 3.0])
    assert float(ds.band_min_detected_accel.item()) == 3.0
    assert np.all(ds.rel_error.sel(accel_amplitude=3.0).values < SPACING)
    assert float(ds.rel_error.sel(accel_amplitude=1.0).isel(test_freq_hz=1).item()) < SPACING
    assert np.all(np.isnan(ds.estimate_hz.sel(accel_amplitude=0.3).values))


def test_min_detected_definition():
    from rattlejax._sensor import _min_detected

    amps = np.array([0.5, 1.0, 2.0, 3.0])
    assert _min_detected(amps, np.array([False, False, True, True])) == 2.0
    # non-monotone detection: the smallest amplitude *from which on* every larger one detects
    assert _min_detected(amps, np.array([True, False, True, True])) == 2.0
    assert _min_detected(amps[::-1], np.array([True, True, False, False])) == 2.0  # order-free
    assert np.isnan(_min_detected(amps, np.array([True, True, True, False])))


def test_cli_sensor_estimates_and_saves_bank(tmp_path, capsys):
    from rattlejax.cli import main

    bank_json = tmp_path / "bank.json"
    argv = ["sensor", "--n-bodies", str(K), "--band", "14,28", "--freq", "19.5", "--t-read", "3"]
    assert main(argv + ["--save-bank", str(bank_json)]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.startswith("estimated base frequency"))
    f1 = float(line.split()[-2])
    assert abs(f1 - 19.5) < SPACING * 19.5
    import json

    assert len(json.loads(bank_json.read_text())) == K
    # the saved bank, loaded back, gives the same estimate
    assert main(["sensor", "--bank", str(bank_json), "--freq", "19.5", "--t-read", "3"]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.startswith("estimated base frequency"))
    assert float(line.split()[-2]) == pytest.approx(f1, abs=2e-3)
    # a weak base: not detected (relative to the spin at rest)
    assert main(argv + ["--accel", "0.3"]) == 0
    assert "not detected" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, name",
    [
        (["--n-bodies", "0"], "--n-bodies"),
        (["--band", "30,10"], "band"),
        (["--band", "12"], "--band"),
        (["--t-read", "-1"], "--t-read"),
        (["--threshold", "0"], "--threshold"),
        (["--tilt", "0.1"], "--tilt"),
        (["--accel", "12"], "below g"),
        (["--waveform", "csv"], "needs --vibration"),
        (["--waveform", "random", "--vibration", "docs/data/example_accel.csv"], "--vibration replaces --waveform"),
    ],
)
def test_cli_sensor_bad_input(argv, name, capsys):
    from rattlejax.cli import main

    assert main(["sensor", "--n-bodies", "3", *argv]) == 2
    assert name in capsys.readouterr().err


def test_bad_input(paper1):
    with pytest.raises(ValueError, match="K"):
        design_array(10.0, 30.0, 0)
    with pytest.raises(ValueError, match="K"):
        from_bodies([])
    with pytest.raises(ValueError, match="band"):
        design_array(30.0, 10.0, 3)
    arr = design_array(10.0, 30.0, 3)
    with pytest.raises(ValueError, match="shape"):
        estimate_frequency(arr, np.ones(4))
    with pytest.raises(ValueError, match="threshold"):
        estimate_frequency(arr, np.ones(3), threshold=-1.0)
    with pytest.raises(ValueError, match="t_read"):
        array_response(arr, [20.0], accel_amplitude=3.0, t_read=-1.0)
    with pytest.raises(ValueError, match="scale"):
        scaled_body(paper1, 0.0)
    with pytest.raises(ValueError, match="method"):
        design_array(10.0, 30.0, 3, method="magic")
    with pytest.raises(ValueError, match="baseline"):
        estimate_frequency(arr, np.ones(3), baseline=np.ones(2))
    with pytest.raises(ValueError, match="accel_amplitudes"):
        characterise(10.0, 30.0, [3], accel_amplitudes=[0.0], t_read=[1.0])
    with pytest.raises(ValueError, match="K"):
        characterise(10.0, 30.0, [0], accel_amplitudes=[1.0], t_read=[1.0])


def test_bank_keeps_its_gravity(paper1):
    """A bank placed with another g is simulated with that g (not the default 9.81)."""
    arr = rj.sensor_array_from_bodies([paper1], g=5.0)
    assert arr.g == 5.0
    np.testing.assert_allclose(arr.resonances_hz, [float(rj.predicted_resonance_hz(paper1, 5.0))], rtol=1e-12)
    ds = read_array(arr, rj.Sinusoid(1.0, 14.0), t_read=[0.4])
    sol = rj.simulate(
        rj.Model(paper1, rj.Sinusoid(1.0, 14.0), g=5.0), rj.upright_state(), 0.4, n_save=2, rtol=1e-8, atol=1e-10
    )
    assert abs(float(ds["spin"].values[0, 0]) - float(sol.spin[-1])) < 1e-7
    sol_g = rj.simulate(rj.Model(paper1, rj.Sinusoid(1.0, 14.0)), rj.upright_state(), 0.4, n_save=2)
    assert abs(float(sol_g.spin[-1]) - float(sol.spin[-1])) > 1e-4  # the test can tell the two apart


def test_readings_carry_an_honest_error_estimate(paper1):
    """Every reading has `spin_error`, from the companion run: at the default tolerances it
    bounds the distance to a tight reading."""
    arr = rj.sensor_array_from_bodies([paper1])
    base = rj.Sinusoid(2.0, 19.0)
    r = rj.read_sensor_array(arr, base, t_read=[1.0, 2.0], rtol=1e-6, atol=1e-8)
    tight = rj.read_sensor_array(arr, base, t_read=[1.0, 2.0], rtol=1e-12, atol=1e-14)
    err = np.abs(r.spin.values - tight.spin.values)
    est = r.spin_error.values
    assert r.spin_error.attrs["units"] == "rad/s" and np.all(np.isfinite(est))
    assert np.all(err <= est + 1e-12), (err, est)
    assert np.all(est < 1e-2)
