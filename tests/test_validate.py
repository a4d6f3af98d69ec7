"""Every input check raises a clear error naming the parameter, before compilation.

Regression cases: each was once a silent wrong answer, an internal exception or a
misleading message.
"""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import rattlejax as rj
from rattlejax import _checks as C
from rattlejax import _validate as V

P1 = rj.PRESETS["paper-I"]
A1 = np.asarray(P1.semi_axes)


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
    with pytest.raises(ValueError, match=r"model.base.peak_accel\(\) must be below g = 9.81 m/s\^2"):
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
    body = rj.Rattleback.solid_ellipsoid(
        jnp.array([1.0, -2.0]), jnp.array([[0.04, 0.01, 0.009]] * 2), jnp.array([0.1, 0.1])
    )
    with pytest.raises(ValueError, match=r"mass.*-2\.0 kg \(at index \(1,\)\)"):
        rj.check_body(body)


def test_unknown_preset():
    with pytest.raises(ValueError, match="valid presets"):
        rj.get_preset("paper-III")
    with pytest.raises(TypeError, match="preset name"):
        rj.get_preset(["paper-I"])


# --------------------------------------------------------------------------- linear analysis


BAD_BODIES = {
    "negative mass": (
        lambda: rj.Rattleback(-P1.mass, P1.semi_axes, P1.principal_inertia, P1.delta),
        r"mass must be finite and > 0 kg, got -0\.0007",
    ),
    "negative a2": (
        lambda: rj.Rattleback.solid_ellipsoid(7e-4, (A1[0], -0.01, A1[2]), 0.16),
        r"semi_axes must be finite and > 0 m, got -0\.01 m \(at index \(1,\)\)",
    ),
    "centre of mass outside": (
        lambda: rj.Rattleback.solid_ellipsoid(7e-4, A1, 0.16, 0.02),
        r"com_offset must lie inside the body.*h = 0\.02 m.*valid range: -0\.009968 < com_offset",
    ),
    "centre of mass above the body": (
        lambda: rj.Rattleback.solid_ellipsoid(7e-4, A1, 0.16, -0.011),
        r"com_offset must lie inside the body",
    ),
    "triangle inequality": (
        lambda: rj.Rattleback(7e-4, A1, (1e-8, 1e-8, 3e-8), 0.16),
        r"triangle inequalities.*I33 = 3e-08 > I11 \+ I22 = 2e-08",
    ),
}
LINEAR = {
    "predicted_resonance_hz": lambda b: rj.predicted_resonance_hz(b),
    "mode_frequencies": lambda b: rj.mode_frequencies(b),
    "mode_frequencies autodiff": lambda b: rj.mode_frequencies(b, method="autodiff"),
    "modes": lambda b: rj.modes(b, 0.5),
    "modes of a Model": lambda b: rj.modes(rj.Model(b)),
    "rest_eigenvalues": lambda b: rj.rest_eigenvalues(b),
    "jacobian": lambda b: rj.jacobian(rj.Model(b), rj.upright_spin_state(0.0)),
    "jacobian_analytic": lambda b: rj.jacobian_analytic(b),
}


@pytest.mark.parametrize("fn", list(LINEAR))
@pytest.mark.parametrize("case", list(BAD_BODIES))
def test_linear_analysis_refuses_impossible_bodies(case, fn):
    """These once returned numbers: 20.1258 Hz for a negative mass, (10.06, 0.315) Hz for a2 < 0, ..."""
    make, match = BAD_BODIES[case]
    with pytest.raises(ValueError, match=match):
        LINEAR[fn](make())


def test_linear_analysis_other_arguments(paper1):
    with pytest.raises(ValueError, match="g must be finite and > 0 m/s\\^2, got 0.0"):
        rj.mode_frequencies(paper1, g=0.0)
    with pytest.raises(ValueError, match="g must be"):
        rj.rest_eigenvalues(paper1, g=-9.81)
    with pytest.raises(ValueError, match="spin must be finite"):
        rj.modes(paper1, np.nan)
    with pytest.raises(ValueError, match="spin must be a single number"):
        rj.modes(paper1, [0.1, 0.2])
    with pytest.raises(ValueError, match=r"state must have shape \(6,\)"):
        rj.modes(paper1, state=jnp.zeros(5))
    with pytest.raises(ValueError, match="unit vector"):
        rj.modes(paper1, state=jnp.zeros(6))
    with pytest.raises(ValueError, match=r"y must have shape \(6,\).*got shape \(2, 6\)"):
        rj.jacobian(rj.Model(paper1), jnp.zeros((2, 6)))
    with pytest.raises(ValueError, match="t must be finite"):
        rj.jacobian(rj.Model(paper1), rj.upright_spin_state(0.0), t=np.inf)
    with pytest.raises(TypeError, match="model must be a rattlejax.Model"):
        rj.jacobian(paper1, rj.upright_spin_state(0.0))
    with pytest.raises(ValueError, match=r"J must have shape \(6, 6\)"):
        rj.characteristic_eigenvalues(jnp.zeros((4, 4)))
    with pytest.raises(TypeError, match="model_or_body"):
        rj.modes("paper-I")
    with pytest.raises(ValueError, match="method"):
        rj.mode_frequencies(paper1, method="fd")


def test_linear_analysis_accepts_unstable_bodies_quietly():
    """An unstable upright body is a valid input of the linear analysis: NaN frequency, real roots, no warning."""
    tall = rj.Rattleback.solid_ellipsoid(1.0, (0.04, 0.01, 0.02), 0.1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lam = np.asarray(rj.rest_eigenvalues(tall))
    assert np.max(lam.real) > 0  # a growing root


def test_linear_analysis_stays_traceable():
    """Tracers are not checked eagerly: jit, vmap and grad still work (tests/test_linear.py covers
    the vmapped and differentiated `mode_frequencies` the notebooks use)."""
    bodies = jax.tree.map(lambda *x: jnp.stack(x), P1, rj.PRESETS["paper-II"])
    lam = jax.jit(jax.vmap(rj.rest_eigenvalues))(bodies)
    np.testing.assert_allclose(np.asarray(lam[0]), np.asarray(rj.rest_eigenvalues(P1)), rtol=1e-12)
    g = jax.grad(lambda d: jnp.imag(rj.rest_eigenvalues(rj.Rattleback.solid_ellipsoid(P1.mass, P1.semi_axes, d))[1]))(
        0.16
    )
    assert np.isfinite(float(g)) and float(g) != 0.0
    # a traced invalid body is not refused (nothing concrete to check): numbers or NaN, no exception
    bad = jax.tree.map(lambda x: -x, P1)
    jax.jit(rj.jacobian_analytic)(bad)


# --------------------------------------------------------------------------- bodies


@pytest.mark.parametrize(
    "make, match",
    [
        (
            lambda: rj.Rattleback.solid_ellipsoid(7e-4, (0.047, 0.0104), 0.16),
            r"semi_axes must have shape \(3,\).*got shape \(2,\)",
        ),
        (lambda: rj.Rattleback(7e-4, (0.047, 0.0104), (1e-7, 1e-7, 1e-7), 0.16), r"semi_axes must have shape \(3,\)"),
        (
            lambda: rj.Rattleback(7e-4, (0.047, 0.0104, 0.01, 0.01), (1e-7, 1e-7, 1e-7), 0.16),
            r"semi_axes.*got shape \(4,\)",
        ),
        (
            lambda: rj.Rattleback(7e-4, A1, (1e-7, 1e-7), 0.16),
            r"principal_inertia must have shape \(3,\).*got shape \(2,\)",
        ),
        (lambda: rj.Rattleback(7e-4, A1, 1e-7, 0.16), r"principal_inertia must have shape \(3,\).*got shape \(\)"),
        (lambda: rj.Rattleback([7e-4, 8e-4], A1, (1e-7, 1e-7, 1e-7), [0.1, 0.2, 0.3]), "same shape"),
        (lambda: rj.Rattleback.from_inertia_tensor(1.0, A1, np.full((3, 3), np.nan)), "inertia must be finite"),
        (lambda: rj.Rattleback.from_inertia_tensor(1.0, A1, np.eye(2)), r"inertia must have shape \(3, 3\)"),
    ],
)
def test_body_shapes(make, match):
    """Two semi-axes once built I33 from a clamped index; wrong lengths raised IndexError/TypeError."""
    with pytest.raises(ValueError, match=match):
        make()


@pytest.mark.parametrize(
    "make, match",
    [
        (
            lambda: rj.Rattleback("7e-4", A1, (1e-7, 1e-7, 1e-7), 0.16),
            r"mass must be a real number in kg, got '7e-4' \(str\)",
        ),
        (lambda: rj.Rattleback(7e-4, ["a", "b", "c"], (1e-7, 1e-7, 1e-7), 0.16), "semi_axes must be a real number"),
        (lambda: rj.Rattleback(7e-4, A1, (1e-7, 1e-7, 1e-7), None), "delta must be a real number"),
        (lambda: rj.Rattleback(7e-4, A1, (1e-7, 1e-7, 1e-7), 0.16, 1j), "com_offset.*complex"),
        (lambda: rj.Rattleback(True, A1, (1e-7, 1e-7, 1e-7), 0.16), "mass must be a real number"),
        (lambda: rj.Rattleback.from_inertia_tensor(1.0, A1, "eye"), "inertia must be a real number"),
        (lambda: rj.check_body("paper-I"), "body must be a rattlejax.Rattleback"),
    ],
)
def test_body_types(make, match):
    with pytest.raises(TypeError, match=match):
        make()


def test_batched_body_shapes_are_accepted():
    b = rj.Rattleback.solid_ellipsoid(jnp.full(4, 7e-4), jnp.tile(A1, (4, 1)), jnp.linspace(0.1, 0.2, 4))
    assert b.semi_axes.shape == (4, 3) and b.principal_inertia.shape == (4, 3)
    rj.check_body(b)


# --------------------------------------------------------------------------- simulate


@pytest.mark.parametrize("freq", [0.0, -19.0, np.nan, np.inf])
def test_simulate_refuses_bad_forcing_frequency(paper1, freq):
    """Zero and negative frequencies once ran; NaN or inf ran a million steps before a solver message."""
    with pytest.raises(ValueError, match=r"base\.freq_hz must be finite and > 0 Hz"):
        run(rj.Model(paper1, rj.Sinusoid(3.0, freq)), t1=0.1)


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("accel_amplitude", np.nan, r"base\.accel_amplitude must be finite"),
        ("phase", np.inf, r"base\.phase must be finite"),
    ],
)
def test_simulate_refuses_non_finite_sinusoid(paper1, field, value, match):
    kw = {"accel_amplitude": 3.0, "freq_hz": 19.0, "phase": 0.0, field: value}
    with pytest.raises(ValueError, match=match):
        run(rj.Model(paper1, rj.Sinusoid(**kw)), t1=0.1)


def test_simulate_refuses_bad_shapes_and_types(paper1):
    with pytest.raises(ValueError, match=r"y0 must have shape \(6,\).*got shape \(2, 6\).*one state per call"):
        run(y0=jnp.stack([rj.upright_state()] * 2))
    with pytest.raises(TypeError, match=r"t1 must be a real number in s, got '1' \(str\)"):
        run(t1="1")
    with pytest.raises(TypeError, match="t0 must be a real number"):
        run(t0=None)
    with pytest.raises(ValueError, match="t1 must be a single number"):
        run(t1=np.array([1.0, 2.0]))
    with pytest.raises(TypeError, match="y0 must be a real number"):
        run(y0=["0", "0", "0", "0", "0", "-1"])
    with pytest.raises(TypeError, match="model must be a rattlejax.Model"):
        rj.simulate(paper1, rj.upright_state(), 1.0)
    with pytest.raises(TypeError, match="base must be an excitation"):
        run(rj.Model(paper1, base=3.0))
    with pytest.raises(TypeError, match="freq_hz must be a real number in Hz"):
        rj.Sinusoid(3.0, "19")


def test_simulate_refuses_non_finite_save_times(paper1):
    """A NaN save time once ran the solve and then said "non-finite state"."""
    with pytest.raises(ValueError, match="ts must be finite"):
        run(t1=1.0, ts=np.array([0.0, np.nan, 1.0]))
    with pytest.raises(ValueError, match="ts must be a non-empty 1-D array"):
        run(t1=1.0, ts=np.array([]))


def test_check_save_times():
    C.check_save_times(np.linspace(0, 1, 5), 0.0, 1.0)
    with pytest.raises(ValueError, match="ts must be finite, got nan s"):
        C.check_save_times([0.0, np.nan, 1.0], 0.0, 1.0)
    with pytest.raises(ValueError, match="non-empty 1-D"):
        C.check_save_times([], 0.0, 1.0)
    with pytest.raises(ValueError, match=r"non-decreasing, got ts\[1\] = 0.5 s followed by ts\[2\] = 0.2 s"):
        C.check_save_times([0.0, 0.5, 0.2], 0.0, 1.0)
    with pytest.raises(ValueError, match=r"inside \[t0, t1\]"):
        C.check_save_times([0.0, 2.0], 0.0, 1.0)
    with pytest.raises(TypeError, match="ts must be"):
        C.check_save_times(["0", "1"], 0.0, 1.0)


def test_check_state_batched():
    y = jnp.stack([rj.upright_state()] * 3)
    C.check_state(y, batched=True)
    with pytest.raises(ValueError, match=r"y0 must have shape \(6,\)"):
        C.check_state(y)
    bad = y.at[1, 5].set(-2.0)
    with pytest.raises(ValueError, match=r"\|u\| = 2\.0.*at index \(1,\)"):
        C.check_state(bad, batched=True)


def test_excitation_checks_of_other_waveforms(paper1):
    tone = rj.MultiTone([1.0, 2.0], [10.0, 20.0])
    V.check_excitation(tone, g=9.81)
    with pytest.raises(ValueError, match="below g"):
        V.check_excitation(rj.MultiTone([6.0, 6.0], [10.0, 20.0]), g=9.81)
    broken = jax.tree.map(lambda x: x * np.nan, tone)  # built around the constructor's checks
    with pytest.raises(ValueError, match="must be finite"):
        V.check_excitation(broken, g=9.81)


# --------------------------------------------------------------------------- the helpers themselves


def test_helper_messages():
    with pytest.raises(ValueError, match=r"^x must be finite and > 0 kg, got -1\.0 kg \(valid range: \(0, inf\) kg\)$"):
        C.check_positive("x", -1.0, "kg")
    with pytest.raises(
        ValueError,
        match=r"^x must be finite and >= 0 m, got -1\.0 m \(at index \(1,\)\) \(valid range: \[0, inf\) m\)$",
    ):
        C.check_nonnegative("x", [1.0, -1.0], "m")
    with pytest.raises(ValueError, match=r"x must lie in \(0, 1\]"):
        C.check_in_range("x", 0.0, 0, 1, closed=(False, True))
    C.check_in_range("x", 1.0, 0, 1, closed=(False, True))
    with pytest.raises(TypeError, match="n must be an int, got True"):
        C.check_int("n", True)
    with pytest.raises(ValueError, match="n must be an int >= 1, got 0"):
        C.check_int("n", 0, 1)
    with pytest.raises(TypeError, match="flag must be True or False"):
        C.check_bool("flag", "yes")
    with pytest.raises(ValueError, match="w must be one of 'a', 'b', got 'c'"):
        C.check_choice("w", "c", ("a", "b"))
    with pytest.raises(ValueError, match="w must be one of"):
        C.check_choice("w", ["a"], ("a", "b"))


def test_helpers_skip_tracers():
    """Inside jit the eager checks see tracers and let them through (shapes are still checked)."""

    seen = []

    @jax.jit
    def f(x):
        seen.append(C.is_traced(x))
        C.check_positive("x", x)
        C.check_state(jnp.concatenate([x * jnp.zeros(5), x[None]]), name="y")
        return x

    assert float(f(-1.0)) == -1.0 and seen == [True]
    assert not C.is_traced(-1.0, jnp.zeros(3))
    with pytest.raises(ValueError, match="x must be finite and > 0"):
        C.check_positive("x", -1.0)

    @jax.jit
    def g(y):
        C.check_state(y)
        return y

    with pytest.raises(ValueError, match="shape"):
        g(jnp.zeros((2, 6)))


def test_the_window_and_read_time_checks_are_shared():
    """One definition each: the harvester's run and window, the sensor bank's read-out times."""
    C.check_window(2.0, 1.0)
    for t1, t_avg, match in ((0.0, 1.0, "t1 must be > 0 s"), (1.0, 2.0, "t_avg must satisfy"), ([1.0], 1.0, "scalars")):
        with pytest.raises(ValueError, match=match):
            C.check_window(t1, t_avg)
    np.testing.assert_array_equal(C.check_read_times(0.5), [0.5])
    for t, match in ((0.0, "> 0 s"), ([1.0, 0.5], "non-decreasing"), ([1.0, np.nan], "finite"), ("1", "t_read")):
        with pytest.raises((ValueError, TypeError), match=match):
            C.check_read_times(t)
