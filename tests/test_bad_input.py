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


_BELOW_G = (
    r"must be below g = 9\.81 m/s\^2, otherwise the body leaves the platform \(the rolling model assumes contact\)"
)


def _paper():
    return rj.PRESETS["paper-I"]


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: rj.simulate(rj.Model(_paper(), rj.Sinusoid(10.0, 19.0)), rj.upright_state(), 0.1), "model.base"),
        (lambda: rj.sweep(_paper(), [19.0], accel_amplitude=10.0, progress=False), "accel_amplitude"),
        (lambda: rj.harvest(_paper(), rj.Sinusoid(-12.0, 19.0), load=1e-7, t1=1.0, t_avg=0.5), "base.peak_accel()"),
        (lambda: rj.harvest_dataset(_paper(), [19.0], [10.0], [1e-7], t1=1.0, t_avg=0.5), "accel_amplitude"),
        (
            lambda: rj.array_response(rj.design_sensor_array(12.0, 30.0, 2), [19.0], accel_amplitude=9.9, t_read=1.0),
            "accel_amplitude",
        ),
        (
            lambda: rj.read_sensor_array(rj.design_sensor_array(12.0, 30.0, 2), rj.Sinusoid(9.9, 19.0), t_read=1.0),
            "base.peak_accel()",
        ),
    ],
    ids=["simulate", "sweep", "harvest", "harvest_dataset", "array_response", "read_sensor_array"],
)
def test_every_entry_point_refuses_g_with_one_message(call, name):
    """One check (`check_below_g`), one message naming the parameter, wherever the platform's
    acceleration reaches g."""
    with pytest.raises(ValueError, match=_BELOW_G) as e:
        call()
    assert str(e.value).startswith(name), str(e.value)
