r"""Fixed-step explicit Runge-Kutta integration in a `lax` loop: the sweep's fast path.

The adaptive diffrax path is the reference; this path trades step-size control for a
cheap loop whose running statistics (peak rates, contact force) are taken at *every*
step for free: the first stage of each step evaluates the accelerations at $y_n$, and the
contact force is assembled from them without another vector-field evaluation.

Every tableau here is cross-checked against `diffrax` with `ConstantStepSize` in
`tests/test_sweep.py` (same tableau, same steps, same answer to round-off).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ._dynamics import Model, _accelerations, _contact_force_vector


def _tableau(name: str):
    """Return (c, a_lower, b) as numpy arrays for a named explicit RK method."""
    if name == "rk4":
        c = np.array([0.5, 0.5, 1.0])
        a = (np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0]))
        b = np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6])
        return c, a, b
    if name in ("tsit5", "dopri5", "dopri8"):
        import diffrax

        solver = {"tsit5": diffrax.Tsit5, "dopri5": diffrax.Dopri5, "dopri8": diffrax.Dopri8}[name]
        tab = solver.tableau
        return np.asarray(tab.c), tuple(np.asarray(x) for x in tab.a_lower), np.asarray(tab.b_sol)
    raise ValueError(f"unknown fixed-step method {name!r}")


#: Fixed-step methods and their number of vector-field evaluations per step.
FIXED_METHODS = {"rk4": 4, "tsit5": 6, "dopri5": 6, "dopri8": 12}

#: Steps unrolled per loop iteration. On CPU the per-iteration cost of an XLA while loop
#: dominates a small vmapped RK step: unrolling 8 RK4 steps made a step 1.5-4x cheaper
#: (BENCHMARKS.md). Step counts are rounded up to a multiple of this.
UNROLL = {"rk4": 8, "tsit5": 2, "dopri5": 2, "dopri8": 1}


def rhs_and_contact(t, y, model: Model):
    """Vector field and the contact force's normal and tangential parts at one state.

    Same formulas as `rattlejax.contact_force`, sharing one call to `_accelerations`.
    """
    acc = _accelerations(t, y, model)
    wdot, udot = acc[0], acc[1]
    f = _contact_force_vector(t, y, model, acc)
    u = y[3:]
    fn = jnp.dot(f, u)
    ft_vec = f - fn * u
    ft = jnp.sqrt(jnp.dot(ft_vec, ft_vec))
    return jnp.concatenate([wdot, udot]), fn, ft


def _lane_stats(y, fn, ft):
    mu = jnp.where(fn > 0, ft / jnp.where(fn > 0, fn, 1.0), jnp.inf)
    return jnp.stack([jnp.abs(y[0]), jnp.abs(y[1]), fn, mu])


def _merge(stats, new):
    return jnp.stack(
        [
            jnp.maximum(stats[0], new[0]),
            jnp.maximum(stats[1], new[1]),
            jnp.minimum(stats[2], new[2]),
            jnp.maximum(stats[3], new[3]),
        ]
    )


def fixed_step_solve(method: str, model: Model, y0, t1, n_steps, window, n_loop=None):
    r"""Integrate one lane from 0 to `t1` in `n_steps` equal steps, keeping running statistics.

    **Arguments:**

    - `method`: a key of `FIXED_METHODS`.
    - `model`: a `Model` (one lane).
    - `y0`: state, shape (6,).
    - `t1`: final time (s), scalar array.
    - `n_steps`: number of steps, a multiple of `UNROLL[method]` (int array; may differ
        between vmapped lanes, the loop then runs to the largest and masks the others).
    - `window`: `(t_a, t_b)` in s: the spin is averaged over the grid points inside it.
    - `n_loop`: loop length, >= `n_steps`; pass the chunk's largest `n_steps`, *not*
        batched under `vmap`: a batched trip count makes vmap build a loop with a
        per-lane predicate, which measured 2x-5x slower on CPU than this masked loop.

    **Returns:**

    A dict with the final state `y1`, `stats` = (max |w1|, max |w2|, min normal force,
    max friction demand) over all grid points, `win_mean` (mean spin over the window's
    grid points, NaN if none lies in it) and `ok` (final state finite).
    """
    c, a_lower, b = _tableau(method)
    dt = t1 / n_steps
    ta, tb = window

    def spin(y):
        return -jnp.dot(y[:3], y[3:])

    K = UNROLL[method]

    def block(i, carry):
        for j in range(K):
            k = i * K + j
            new = step(k, carry)
            active = k < n_steps
            carry = jax.tree_util.tree_map(lambda a, b: jnp.where(active, a, b), new, carry)
        return carry

    def step(i, carry):
        y, stats, wsum, wcnt = carry
        t = i * dt
        k1, fn, ft = rhs_and_contact(t, y, model)
        stats = _merge(stats, _lane_stats(y, fn, ft))
        inwin = (t >= ta) & (t <= tb)
        wsum = wsum + jnp.where(inwin, spin(y), 0.0)
        wcnt = wcnt + inwin
        ks = [k1]
        for ci, ai in zip(c, a_lower):
            yi = y
            for aij, kj in zip(ai, ks):
                if aij != 0.0:
                    yi = yi + (dt * float(aij)) * kj
            wdot, udot, *_ = _accelerations(t + float(ci) * dt, yi, model)
            ks.append(jnp.concatenate([wdot, udot]))
        incr = 0.0
        for bi, ki in zip(b, ks):
            if bi != 0.0:
                incr = incr + float(bi) * ki
        return y + dt * incr, stats, wsum, wcnt

    init_stats = jnp.array([0.0, 0.0, jnp.inf, -jnp.inf])
    carry = (y0, init_stats, jnp.zeros(()), jnp.zeros((), dtype=jnp.int32))
    n_loop = n_steps if n_loop is None else n_loop
    y1, stats, wsum, wcnt = jax.lax.fori_loop(0, -(-n_loop // K), block, carry)
    _, fn, ft = rhs_and_contact(t1, y1, model)
    stats = _merge(stats, _lane_stats(y1, fn, ft))
    inwin = (t1 >= ta) & (t1 <= tb)
    wsum = wsum + jnp.where(inwin, spin(y1), 0.0)
    wcnt = wcnt + inwin
    ok = jnp.all(jnp.isfinite(y1))
    win_mean = jnp.where(wcnt > 0, wsum / jnp.maximum(wcnt, 1), jnp.nan)  # empty window: NaN, not 0
    return dict(y1=y1, stats=stats, win_mean=win_mean, ok=ok)

