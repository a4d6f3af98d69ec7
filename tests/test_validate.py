"""Every input check raises a clear error naming the parameter, before compilation."""

import warnings

import jax.numpy as jnp
import numpy as np
import pytest

import rattlejax as rj


def run(model=None, y0=None, t1=1.0, **kw):
    model = model or rj.Model(rj.PRESETS["paper-I"])
    y0 = rj.upright_state() if y0 is None else y0
    return rj.simulate(model, y0, t1, **kw)


@pytest.mark.parametrize(
    "body, match",
    [
        (lambda: rj.Rattleback.solid_ellipsoid(-1.0, (0.04, 0.01, 0.009), 0.1), "mass"),
        (lambda: rj.Rattleback.solid_ellipsoid(1.0, (0.04, 0.0, 0.009), 0.1), "semi_axes"),
        (lambda: rj.Rattleback(1.0, (0.04, 0.01, 0.009), (1e-6, -1e-6, 1e-6), 0.1), "principal_inertia"),
        (lambda: rj.Rattleback(1.0, (0.04, 0.01, 0.009), (1e-6, 1e-6, 3e-6), 0.1), "triangle"),
        (lambda: rj.Rattleback.solid_ellipsoid(1.0, (0.04, 0.01, 0.009), np.nan), "delta"),
        (lambda: rj.Rattleback.solid_ellipsoid(1.0, (0.04, 0.01, 0.009), 0.1, com_offset=0.02), "com_offset"),
    ],
)
def test_bad_body(body, match):
    with pytest.raises(ValueError, match=match):
        run(rj.Model(body()))


def test_bad_state_and_times(paper1):
    with pytest.raises(ValueError, match="unit vector"):
        run(y0=jnp.array([0, 0, 0, 0.1, 0.1, -1.0]))
    with pytest.raises(ValueError, match="shape"):
        run(y0=jnp.zeros(5))
    with pytest.raises(ValueError, match="t1 must be > t0"):
        run(t1=-1.0)
    with pytest.raises(ValueError, match="t1 must be finite"):
        run(t1=np.inf)
    with pytest.raises(ValueError, match="rtol"):
        run(rtol=-1.0)
    with pytest.raises(ValueError, match="tilt"):
        rj.upright_state(tilt=(0.8, 0.8))


def test_base_acceleration_above_g(paper1):
    with pytest.raises(ValueError, match="base acceleration amplitude must be below g"):
        run(rj.Model(paper1, base=rj.Sinusoid(10.0, 19.0)))


def test_negative_drag(paper1):
    with pytest.raises(ValueError, match="drag"):
        run(rj.Model(paper1, drag=rj.SpinLoad(-1.0)))


def test_unstable_upright_warns():
    tall = rj.Rattleback.solid_ellipsoid(1.0, (0.04, 0.01, 0.02), 0.1)  # a2^2/a3 = 0.005 < a3
    with pytest.warns(rj.UnstableUprightWarning, match="unstable"):
        rj.check_body(tall)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rj.check_body(rj.PRESETS["paper-I"])


def test_batched_body_error_names_lane():
    body = rj.Rattleback.solid_ellipsoid(jnp.array([1.0, -2.0]), jnp.array([[0.04, 0.01, 0.009]] * 2), jnp.array([0.1, 0.1]))
    with pytest.raises(ValueError, match=r"mass.*batch index \(1,\)"):
        rj.check_body(body)


def test_unknown_preset():
    with pytest.raises(ValueError, match="valid presets"):
        rj.get_preset("paper-III")
