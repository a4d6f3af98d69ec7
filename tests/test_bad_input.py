"""Bad input, round two: each case a probe of the public API found, refused with a clear error
that names the parameter before anything is compiled (docs/errors.md)."""

import numpy as np
import pytest

import rattlejax as rj

P1 = rj.PRESETS["paper-I"]


@pytest.mark.parametrize(
    "call, exc, match",
    [
        (lambda: rj.optimal_load(P1, [19.0, 20.0], accel_amplitude=3.0, t1=2.0, t_avg=1.0), ValueError, "freq_hz"),
        (lambda: rj.optimal_load(P1, 19.0, accel_amplitude=[1.0, 3.0], t1=2.0, t_avg=1.0), ValueError, "accel"),
        (lambda: rj.read_sensor_array(P1, rj.Sinusoid(1.0, 19.0), t_read=[1.0]), TypeError, "SensorArray"),
        (lambda: rj.array_response(P1, [19.0], accel_amplitude=1.0, t_read=[1.0]), TypeError, "SensorArray"),
        (lambda: rj.design_for_resonance(30.0, free=3), TypeError, "free must be parameter names"),
        (lambda: rj.design_for_resonance("30"), TypeError, "target_hz"),
        (lambda: rj.sweep(P1, [18.0], t1="1", progress=False), TypeError, "t1"),
        (lambda: rj.sweep(P1, "abc", progress=False), TypeError, "freqs_hz"),
        (lambda: rj.save_body(P1, "/proc/rattlejax/body.json"), ValueError, "cannot write the body file"),
    ],
)
def test_refused_with_the_parameter_named(call, exc, match):
    with pytest.raises(exc, match=match):
        call()


def test_unstable_bodies_have_no_resonance_in_every_entry_point():
    unstable = rj.Rattleback.solid_ellipsoid(7e-4, (0.047, 0.0104, 0.02), 0.16)
    assert np.isnan(float(rj.predicted_resonance_hz(unstable)))
    with pytest.raises(ValueError):
        rj.sensor_array_from_bodies([P1, unstable])


def test_cli_refuses_an_output_it_cannot_write_before_the_run(capsys):
    from rattlejax.cli import main

    assert main(["sweep", "--n-freq", "2", "--out", "/proc/rattlejax/x.nc"]) == 2
    err = capsys.readouterr().err
    assert "cannot write '/proc/rattlejax/x.nc'" in err and "kernel interface" in err
