"""Whole-run physics: conservation, reversibility, relative equilibria, the paper's phenomena."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import random_body

import rattlejax as rj


def energies(sol, model):
    return np.asarray(jax.vmap(rj.energy, (0, None))(sol.ys, model))


@pytest.mark.parametrize("seed", range(3))
def test_energy_conserved_and_unit_vertical(seed):
    rng = np.random.default_rng(100 + seed)
    body = random_body(rng, with_offset=seed > 0)
    model = rj.Model(body)
    y0 = rj.upright_state(tilt=(0.05, -0.03), omega=(0.5, -0.3, rng.uniform(-6, 6)))
    sol = rj.simulate(model, y0, 5.0, n_save=201)
    E = energies(sol, model)
    assert np.max(np.abs(E - E[0])) / abs(E[0]) < 1e-9
    unorm = np.linalg.norm(np.asarray(sol.ys[:, 3:]), axis=1)
    assert np.max(np.abs(unorm - 1)) < 1e-9


def test_energy_decreases_monotonically_with_drag(paper1):
    model = rj.Model(paper1, drag=rj.paper_drag("cgs"))
    sol = rj.simulate(model, rj.upright_state(tilt=(0.05, 0.05), omega=(0, 0, -5.0)), 3.0, n_save=301)
    E = energies(sol, model)
    assert np.all(np.diff(E) <= 1e-15 * E[0])
    assert E[-1] < E[0] * (1 - 1e-6)


def test_time_reversibility(rng):
    body = random_body(rng)
    model = rj.Model(body)
    y0 = rj.upright_state(tilt=(0.04, 0.02), omega=(0.3, 0.1, 2.0))
    fwd = rj.simulate(model, y0, 2.0, n_save=2)
    y1 = fwd.ys[-1]
    back = rj.simulate(model, jnp.concatenate([-y1[:3], y1[3:]]), 2.0, n_save=2)
    y2 = back.ys[-1]
    np.testing.assert_allclose(np.asarray(jnp.concatenate([-y2[:3], y2[3:]])), np.asarray(y0), atol=1e-7)


@pytest.mark.parametrize("w3", [-4.0, 3.0])
def test_upright_spin_is_relative_equilibrium(paper1, w3):
    y0 = jnp.array([0.0, 0.0, w3, 0.0, 0.0, -1.0])
    assert np.max(np.abs(np.asarray(rj.vector_field(0.0, y0, rj.Model(paper1))))) == 0.0
    sol = rj.simulate(rj.Model(paper1), y0, 2.0, n_save=3)
    np.testing.assert_allclose(np.asarray(sol.ys[-1]), np.asarray(y0), atol=1e-12)


def test_spin_reversal(paper1):
    """Paper Fig. reversal: spun against its preferred direction, paper-I reverses; not the other way."""
    model = rj.Model(paper1)
    against = rj.simulate(model, rj.upright_state(omega=(0, 0, -5.0)), 10.0, n_save=201)
    assert float(against.spin[0]) == pytest.approx(-5.0, abs=0.01)
    assert float(against.spin[-1]) > 4.0
    along = rj.simulate(model, rj.upright_state(omega=(0, 0, 5.0)), 10.0, n_save=201)
    assert float(jnp.min(along.spin)) > 4.0


def test_vibrating_platform_spins_up_near_resonance(paper1):
    """Paper section 3: with 3 m/s^2 base acceleration paper-I spins much faster near 19 Hz."""
    spin = {}
    for f in (10.0, 19.0, 30.0):
        sol = rj.simulate(rj.Model(paper1, base=rj.Sinusoid(3.0, f)), rj.upright_state(), 10.0, n_save=2)
        spin[f] = float(sol.spin[-1])
    assert spin[19.0] > 3 * abs(spin[10.0]) and spin[19.0] > 3 * abs(spin[30.0])
    assert spin[19.0] > 5.0


def test_sinusoid_from_displacement_equals_acceleration_form():
    f = 19.0
    a = rj.Sinusoid(3.0, f)
    d = rj.Sinusoid.from_displacement(3.0 / (2 * np.pi * f) ** 2, f)
    ts = jnp.linspace(0, 0.3, 17)
    np.testing.assert_allclose(
        np.asarray(jax.vmap(d.accel)(ts)), np.asarray(jax.vmap(a.accel)(ts)), rtol=1e-13, atol=1e-13
    )


def test_grad_of_final_spin_wrt_delta_matches_finite_difference(paper1):
    a = paper1.semi_axes

    def final_spin(delta):
        body = rj.Rattleback.solid_ellipsoid(7e-4, a, delta)
        model = rj.Model(body, base=rj.Sinusoid(3.0, 19.0))
        sol = rj.simulate(
            model,
            rj.upright_state(),
            0.5,
            n_save=2,
            rtol=1e-12,
            atol=1e-14,
            adjoint=diffrax.ForwardMode(),
            validate=False,
            throw=False,
        )
        return sol.spin[-1]

    d0 = 0.1638
    g = float(jax.jacfwd(final_spin)(d0))
    eps = 1e-5
    fd = (float(final_spin(d0 + eps)) - float(final_spin(d0 - eps))) / (2 * eps)
    assert g == pytest.approx(fd, rel=1e-5)
    assert abs(g) > 1e-3


def test_solver_failure_is_an_error(paper1):
    with pytest.raises(RuntimeError, match="max_steps"):
        rj.simulate(rj.Model(paper1), rj.upright_state(omega=(0, 0, -5.0)), 5.0, max_steps=10)
    sol = rj.simulate(rj.Model(paper1), rj.upright_state(), 5.0, max_steps=10, throw=False)
    assert sol.result != diffrax.RESULTS.successful


def test_new_parameter_values_do_not_recompile(paper1):
    """Bodies, frequencies, tolerances and horizons are arrays: one trace serves them all."""
    import equinox as eqx

    from rattlejax._simulate import solve_trajectory as _solve

    def go(f, a1, t1, rtol):
        body = rj.Rattleback.solid_ellipsoid(7e-4, (a1, 0.0104, 0.0099), 0.16)
        rj.simulate(rj.Model(body, base=rj.Sinusoid(2.5, f)), rj.upright_state(), t1, n_save=3, rtol=rtol)

    go(11.0, 0.047, 0.05, 1e-8)
    n = eqx.debug.get_num_traces(_solve)
    go(13.0, 0.045, 0.07, 1e-9)
    go(27.5, 0.050, 0.06, 1e-7)
    assert eqx.debug.get_num_traces(_solve) == n


def test_simulate_runs_under_jit_and_grad_with_default_arguments(paper1):
    """`simulate` is traceable as documented: its default largest step follows a traced
    frequency, and the gradient matches a central difference."""
    import jax

    def spin_rate_at_end(a, f=19.0):
        sol = rj.simulate(rj.Model(paper1, rj.Sinusoid(a, f)), rj.upright_state(), t1=0.5)
        return sol.ys[-1, 2]

    eager = float(spin_rate_at_end(3.0))
    assert float(jax.jit(spin_rate_at_end)(3.0)) == pytest.approx(eager, rel=1e-12)
    assert float(jax.jit(lambda f: spin_rate_at_end(3.0, f))(19.0)) == pytest.approx(eager, rel=1e-12)
    h = 1e-5
    fd = (float(spin_rate_at_end(3.0 + h)) - float(spin_rate_at_end(3.0 - h))) / (2 * h)
    assert float(jax.grad(spin_rate_at_end)(3.0)) == pytest.approx(fd, rel=1e-6)


@pytest.mark.parametrize("dtmax", [0.0, -0.01, float("nan")])
def test_simulate_refuses_a_step_limit_that_never_finishes(paper1, dtmax):
    with pytest.raises(ValueError, match="dtmax"):
        rj.simulate(rj.Model(paper1, rj.Sinusoid(3.0, 19.0)), rj.upright_state(), t1=0.5, dtmax=dtmax)


def test_simulate_takes_numpy_ints_and_refuses_a_batched_base(paper1):
    import numpy as np

    sol = rj.simulate(rj.Model(paper1, rj.Sinusoid(3.0, 19.0)), rj.upright_state(), t1=0.5, n_save=np.int64(11))
    assert sol.ys.shape == (11, 6)
    with pytest.raises(ValueError, match="one trajectory"):
        rj.simulate(rj.Model(paper1, rj.Sinusoid(3.0, np.array([19.0, 20.0]))), rj.upright_state(), t1=0.5)
