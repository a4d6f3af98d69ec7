"""Linear analysis: closed form vs autodiff, characteristic polynomial, spin symmetry, labelling."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import random_body as _random_body

import rattlejax as rj


def random_body(rng, with_offset=True):
    """A random body whose upright rest is stable (conftest's may not be, for h < 0)."""
    while True:
        b = _random_body(rng, with_offset)
        if float(jnp.min(b.radii_of_curvature)) > float(b.com_height):
            return b


REST = jnp.array([0.0, 0.0, 0.0, 0.0, 0.0, -1.0])


def _bodies(rng, n, with_offset):
    bs = [random_body(rng, with_offset) for _ in range(n)]
    return jax.tree.map(lambda *x: jnp.stack(x), *bs)


# Jitted once per session: eager vmap dispatches (and compiles) op by op.
_both_jacobians = jax.jit(jax.vmap(lambda b: (rj.jacobian_analytic(b), rj.jacobian(rj.Model(b), REST))))


@pytest.mark.parametrize("with_offset", [False, True])
def test_analytic_jacobian_matches_autodiff(rng, with_offset):
    bodies = _bodies(rng, 64, with_offset)
    Ja, Jd = _both_jacobians(bodies)  # one compile serves both parametrisations
    scale = jnp.max(jnp.abs(Jd), axis=(1, 2), keepdims=True)
    assert float(jnp.max(jnp.abs(Ja - Jd) / scale)) < 1e-9
    if with_offset:
        assert float(jnp.max(jnp.abs(bodies.com_offset))) > 0  # h really exercised


def test_offset_changes_jacobian(paper1):
    """Guard that h enters: a body with h != 0 differs from h = 0 (else the test above is blind to h)."""
    b = rj.Rattleback(paper1.mass, paper1.semi_axes, paper1.principal_inertia, paper1.delta, 1e-3)
    assert float(jnp.max(jnp.abs(rj.jacobian_analytic(b) - rj.jacobian_analytic(paper1)))) > 1.0


def test_characteristic_roots_equal_numpy_eigvals(rng):
    for _ in range(10):
        b = random_body(rng, True)
        J = np.asarray(rj.jacobian_analytic(b))
        ref = np.linalg.eigvals(J)
        closed = np.asarray(rj.rest_eigenvalues(b))
        poly = np.concatenate([np.asarray(rj.characteristic_eigenvalues(jnp.asarray(J))), [0, 0]])
        s = np.max(np.abs(ref))
        for got in (closed, poly):
            # same multiset: a one-to-one nearest matching
            d = np.abs(got[:, None] - ref[None, :])
            rows, cols = __import__("scipy.optimize", fromlist=["x"]).linear_sum_assignment(d)
            assert np.max(d[rows, cols]) < 1e-10 * s


def test_paper_I_numbers(paper1):
    f_c, f_u = rj.mode_frequencies(paper1)
    # paper: 10.06 Hz and 1.15 Hz, resonance 20.12 Hz (eq. ratt1eig)
    assert abs(float(f_c) - 10.06) < 0.005 and abs(float(f_u) - 1.15) < 0.005
    assert abs(float(rj.predicted_resonance_hz(paper1)) - 20.12) < 0.02
    m = rj.modes(paper1, 0.5)
    # paper eq. ratt1_.5: -0.4558 +- j63.226 and 0.006 +- j7.246
    assert abs(float(m.growth_coupled) + 0.4558) < 1e-3
    assert abs(float(m.growth_uncoupled) - 0.006) < 5e-4
    assert abs(2 * np.pi * float(m.freq_coupled_hz) - 63.226) < 5e-3
    assert abs(2 * np.pi * float(m.freq_uncoupled_hz) - 7.246) < 5e-3


def test_autodiff_and_closed_form_frequencies_agree(rng):
    for _ in range(5):
        b = random_body(rng, True)
        a = np.array(rj.mode_frequencies(b))
        d = np.array(rj.mode_frequencies(b, method="autodiff"))
        np.testing.assert_allclose(d, a, rtol=1e-9)
    with pytest.raises(ValueError, match="method"):
        rj.mode_frequencies(b, method="fd")


def test_modes_eigenpairs(paper1):
    m = rj.modes(paper1, 0.7)
    res = m.jacobian @ m.eigenvectors - m.eigenvectors * m.eigenvalues
    assert float(jnp.max(jnp.abs(res))) < 1e-9 * float(jnp.max(jnp.abs(m.eigenvalues)))
    # the first four are two conjugate pairs
    ev = np.asarray(m.eigenvalues)
    assert abs(ev[0] - np.conj(ev[1])) < 1e-9 and abs(ev[2] - np.conj(ev[3])) < 1e-9
    assert abs(ev[4]) < 1e-9 and abs(ev[5]) < 1e-9


def test_spin_sensitivity_matches_finite_difference(paper1):
    e = 1e-5
    mp, mm, m0 = rj.modes(paper1, e), rj.modes(paper1, -e), rj.modes(paper1, 0.0)
    fd_c = (float(mp.growth_coupled) - float(mm.growth_coupled)) / (2 * e)
    fd_u = (float(mp.growth_uncoupled) - float(mm.growth_uncoupled)) / (2 * e)
    assert abs(fd_c - float(m0.sensitivity_coupled)) < 1e-6 * abs(fd_c)
    assert abs(fd_u - float(m0.sensitivity_uncoupled)) < 1e-4 * abs(fd_u) + 1e-9


@pytest.mark.parametrize("spin", [0.3, 0.5, 2.0])
def test_reversing_spin_negates_real_parts(rng, spin):
    for b in [rj.PRESETS["paper-I"], rj.PRESETS["paper-II"], random_body(rng, True)]:
        mp, mm = rj.modes(b, spin), rj.modes(b, -spin)
        for a, c in [(mp.growth_coupled, mm.growth_coupled), (mp.growth_uncoupled, mm.growth_uncoupled)]:
            assert abs(float(a) + float(c)) < 1e-9 * (abs(float(a)) + 1e-12) + 1e-12
        assert abs(float(mp.freq_coupled_hz) - float(mm.freq_coupled_hz)) < 1e-12 * float(mp.freq_coupled_hz)


def test_coupled_label_follows_paper_definition(rng):
    """The coupled mode has the larger |Re lambda| at +-spin, of opposite signs (paper section 4.3)."""
    for b in [rj.PRESETS["paper-I"], rj.PRESETS["paper-II"]] + [random_body(rng, True) for _ in range(5)]:
        mp, mm = rj.modes(b, 0.05), rj.modes(b, -0.05)
        assert abs(float(mp.growth_coupled)) > abs(float(mp.growth_uncoupled))
        assert float(mp.growth_coupled) * float(mm.growth_coupled) < 0
        # the closed-form labelling used by mode_frequencies agrees
        fc, fu = rj.mode_frequencies(b)
        assert abs(float(fc) - float(mp.freq_coupled_hz)) < 1e-3 * float(fc)
    # paper-I: coupled is the fast (pitch) mode and the stable spin is positive
    m = rj.modes(rj.PRESETS["paper-I"], 0.5)
    assert bool(m.coupled_is_fast) and float(m.growth_coupled) < 0


@pytest.mark.parametrize("spin", [0.0, 0.5, -3.0])
def test_no_chirality_no_growth(paper1, spin):
    """a1 = a2 or delta = 0: no preferred direction, real parts vanish at any spin."""
    a = np.asarray(paper1.semi_axes)
    round_body = rj.Rattleback.solid_ellipsoid(7e-4, (a[0], a[0], a[2]), 0.3)
    aligned = rj.Rattleback.solid_ellipsoid(7e-4, a, 0.0)
    for b in (round_body, aligned):
        ev = np.asarray(rj.modes(b, spin).eigenvalues)
        assert np.max(np.abs(ev.real)) < 1e-9 * np.max(np.abs(ev))
    # and the chiral preset does grow/decay (the test can fail)
    assert abs(float(rj.modes(paper1, 0.5).growth_coupled)) > 0.1


def test_vmap_and_grad(rng):
    bodies = _bodies(rng, 8, True)
    fc, fu = jax.jit(jax.vmap(rj.mode_frequencies))(bodies)
    ref = np.array([rj.mode_frequencies(jax.tree.map(lambda x: x[i], bodies)) for i in range(8)])
    np.testing.assert_allclose(np.stack([fc, fu], 1), ref, rtol=1e-12)
    m = jax.vmap(rj.modes)(bodies)
    np.testing.assert_allclose(np.asarray(m.freq_coupled_hz), np.asarray(fc), rtol=1e-9)
    # gradient of the predicted resonance wrt delta vs central difference
    b = rj.PRESETS["paper-I"]
    f = lambda d: rj.predicted_resonance_hz(rj.Rattleback.solid_ellipsoid(b.mass, b.semi_axes, d))
    gd = float(jax.grad(f)(0.1638))
    fd = (float(f(0.1638 + 1e-6)) - float(f(0.1638 - 1e-6))) / 2e-6
    assert abs(gd - fd) < 1e-6 * abs(fd)
    # growth rate differentiable too
    gr = lambda d: rj.modes(rj.Rattleback.solid_ellipsoid(b.mass, b.semi_axes, d), 0.5).growth_coupled
    g1 = float(jax.grad(gr)(0.1638))
    fd1 = (float(gr(0.1638 + 1e-6)) - float(gr(0.1638 - 1e-6))) / 2e-6
    assert abs(g1 - fd1) < 1e-5 * abs(fd1)


def test_modes_bad_input():
    with pytest.raises(TypeError, match="model_or_body"):
        rj.modes("paper-I")


def test_cli_modes_json(capsys):
    import json

    from rattlejax.cli import main

    assert main(["modes", "--preset", "paper-I", "--spin", "-0.5", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["coupled"]["growth_rate_per_s"] > 0.4  # unstable spin direction: coupled mode grows
    assert abs(d["predicted_resonance_hz"] - 20.1258) < 1e-3
    assert main(["modes", "--spin", "inf"]) == 2


@pytest.mark.parametrize("delta", [0.0, 1e-12, 1e-6, np.pi / 4, np.pi / 2])
def test_one_mode_label_for_every_skew_angle(paper1, delta):
    """`modes`, `mode_frequencies` and `predicted_resonance_hz` name the same coupled mode at
    every skew angle, and an aligned body (delta = 0) takes the limit delta -> 0: the paper-I
    shape's resonance stays at 2 x 9.68 Hz, not at twice its slow mode."""
    import equinox as eqx

    body = eqx.tree_at(lambda b: b.delta, paper1, np.float64(delta))
    fc, fu = (float(x) for x in rj.mode_frequencies(body))
    m = rj.modes(body, 0.0)
    assert float(m.freq_coupled_hz) == pytest.approx(fc, rel=1e-9)
    assert float(m.freq_uncoupled_hz) == pytest.approx(fu, rel=1e-9)
    assert float(rj.predicted_resonance_hz(body)) == pytest.approx(2 * fc, rel=1e-12)
    assert bool(m.coupled_is_fast) and fc > fu  # paper-I's shape: the pitch (fast) mode at every delta
    if delta < 1e-5:
        assert fc == pytest.approx(9.6819, abs=1e-3)
        assert 2 * fc == pytest.approx(19.3638, abs=2e-3)


def test_a_quarter_turn_of_the_inertia_is_the_body_with_swapped_moments(paper1):
    import equinox as eqx

    I = np.asarray(paper1.principal_inertia)
    turned = eqx.tree_at(lambda b: b.delta, paper1, np.float64(np.pi / 2))
    swapped = eqx.tree_at(lambda b: (b.delta, b.principal_inertia), paper1, (np.float64(0.0), I[[1, 0, 2]]))
    np.testing.assert_allclose(rj.mode_frequencies(turned), rj.mode_frequencies(swapped), rtol=1e-9)
    assert float(rj.modes(turned).freq_coupled_hz) == pytest.approx(float(rj.modes(swapped).freq_coupled_hz), rel=1e-9)


@pytest.mark.parametrize(
    "body",
    [
        rj.Rattleback.solid_ellipsoid(7e-4, (0.047, 0.0104, 0.02), 0.16),
        rj.Rattleback.solid_ellipsoid(7e-4, (0.047, 0.0104, 0.00997), 0.16, -0.009),
    ],
)
def test_unstable_upright_rest_has_no_resonance(body):
    assert np.isnan(float(rj.predicted_resonance_hz(body)))
    assert np.isnan(float(rj.mode_frequencies(body)[0]))
    assert np.isnan(float(rj.modes(body).freq_coupled_hz))
    with pytest.raises(ValueError):
        rj.sensor_array_from_bodies([rj.PRESETS["paper-I"], body])


@pytest.mark.parametrize("mass", [1e-300, 1e-30, 1e30, 1e300])
def test_mode_frequencies_do_not_depend_on_the_mass_scale(paper1, mass):
    """Mass scales out of the frequencies (inertia scaled with it): no over- or underflow."""
    import equinox as eqx

    k = mass / float(paper1.mass)
    body = eqx.tree_at(
        lambda b: (b.mass, b.principal_inertia), paper1, (np.float64(mass), paper1.principal_inertia * k)
    )
    np.testing.assert_allclose(rj.mode_frequencies(body), rj.mode_frequencies(paper1), rtol=1e-12)
