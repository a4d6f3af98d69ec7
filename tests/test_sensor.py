"""Rattleback sensor bank: scaling law, frequency recovery, bad input."""

import numpy as np
import pytest

import rattlejax as rj
from rattlejax._sensor import (
    array_response,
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


@pytest.fixture(scope="module")
def bank_run():
    arr = design_array(14.0, 28.0, 5)
    ftest = np.array([15.0, 19.5, 26.0])
    n, ok = array_response(arr, ftest, accel_amplitude=3.0, t_read=[3.0])
    return arr, ftest, n, ok


def test_bank_recovers_frequency_within_spacing(bank_run):
    arr, ftest, n, ok = bank_run
    assert ok.all()
    spacing = (28.0 / 14.0) ** (1 / 4) - 1  # relative resonance spacing, 19 %
    for q, f in enumerate(ftest):
        e = estimate_frequency(arr, n[q, :, 0])
        assert e.detected
        assert abs(e.freq_hz - f) < spacing * f, (f, e.freq_hz)
        # the fastest spinner is a neighbour of the true frequency
        assert abs(np.log(arr.resonances_hz[e.index] / f)) < np.log(1 + spacing)


def test_read_array_matches_response(bank_run):
    arr, ftest, n, _ = bank_run
    spins, ok = read_array(arr, rj.MultiTone(3.0, ftest[1]), t_read=3.0)
    assert ok.all()
    np.testing.assert_allclose(spins[:, 0], n[1, :, 0], rtol=1e-9, atol=1e-9)


def test_no_detection_below_threshold(bank_run):
    arr = bank_run[0]
    e = estimate_frequency(arr, np.full(arr.size, 0.1), threshold=1.0)
    assert not e.detected and np.isnan(e.freq_hz)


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
