"""The fixed-step fast path against diffrax with the same tableau and the same steps."""

import diffrax
import jax
import numpy as np
import pytest

import rattlejax as rj


@pytest.mark.parametrize(
    "window",
    [
        (0.6033, 0.6531),  # a 50 ms window, ends between grid points
        (0.2017, 1.0),  # up to t1: the final state is a grid point of the window
    ],
)
def test_fixed_step_window_mean_is_the_mean_over_the_grid_points_inside(paper1, window):
    """The windowed spin of `fixed-dopri8` is the mean of the spin at exactly the grid points
    t_k = k t1 / n (k = 0..n) with t_a <= t_k <= t_b: the same as a constant-step diffrax Dopri8
    solve with the sweep's own step count, saved at those points."""
    f, t1 = 19.0, 1.0
    ds = rj.sweep(paper1, [f], t1=t1, window=window, method="fixed-dopri8", progress=False, chunk_size=2)
    n = int(ds.num_steps[0])
    dt = t1 / n
    grid = np.minimum(np.arange(n + 1) * dt, t1)
    inside = np.flatnonzero((grid >= window[0]) & (grid <= window[1]))
    assert inside.size >= 5
    # one grid point earlier as well: the same window shifted by one step must give a different mean
    ts = grid[np.concatenate([[inside[0] - 1], inside])]
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(rj.vector_field),
        diffrax.Dopri8(),
        0.0,
        t1,
        dt,
        rj.upright_state(),
        args=rj.Model(paper1, rj.Sinusoid(3.0, f)),
        stepsize_controller=diffrax.ConstantStepSize(),
        saveat=diffrax.SaveAt(ts=ts),
        max_steps=n + 1,
    )
    assert int(sol.stats["num_steps"]) == n
    spin = np.asarray(jax.vmap(rj.spin_rate)(sol.ys))
    want, shifted = spin[1:].mean(), spin[:-1].mean()
    assert abs(float(ds.spin[0]) - want) < 1e-10
    assert abs(shifted - want) > 1e-6  # the test can tell a window read one step early
    # without a window the same sweep reports the spin at t1, the last grid point
    if window[1] == t1:
        assert abs(float(ds.spin_t1[0]) - spin[-1]) < 1e-10
