"""The integration entry point: statuses, save grids, fixed vs adaptive stepping."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import rattlejax as rj
from rattlejax import _integrate


def test_status_codes_have_names_and_messages():
    codes = _integrate.STATUS_CODES
    assert codes[0][0] == "successful" and set(rj.STATUS_MEANINGS) == set(codes)
    names = [name for name, _ in codes.values()]
    assert names == [
        "successful",
        "max_steps_reached",
        "dt_min_reached",
        "solver_failure",
        "nonfinite_state",
        "not_computed",
    ]
    R = diffrax.RESULTS
    f = jax.jit(_integrate.status_code)
    assert int(f(R.successful, jnp.asarray(True))) == 0
    assert int(f(R.successful, jnp.asarray(False))) == names.index("nonfinite_state")
    assert int(f(R.max_steps_reached, jnp.asarray(True))) == names.index("max_steps_reached")
    assert int(f(R.dt_min_reached, jnp.asarray(True))) == names.index("dt_min_reached")
    assert int(f(R.singular, jnp.asarray(True))) == names.index("solver_failure")


@pytest.mark.parametrize("t1", [100 / 30, 100 / 12.6, 2.0, 0.1 + 0.2, 7 / 3])
def test_sample_grid_is_non_decreasing_and_inside(t1):
    """(t1 - t0) * (n - 1) / (n - 1) can round above t1 - t0: the grid must stay inside."""
    for n in (2, 3, 17, 101, 1001):
        g = np.asarray(_integrate._grid(jnp.asarray(0.0), jnp.asarray(t1), jnp.asarray(n), n + 5))
        assert np.all(np.diff(g) >= 0) and g[-1] == t1 and g.max() <= t1 and g[0] == 0.0


def test_fixed_steps_converge_to_adaptive(paper1):
    m = rj.Model(paper1, rj.Sinusoid(3.0, 19.0))
    y0 = rj.upright_state()
    ref = rj.integrate(y0, t1=0.5, args=m, stepping=rj.Adaptive(1e-12, 1e-14, 0.1 / 19.0))
    errs = []
    for n in (200, 400):
        out = rj.integrate(y0, t1=0.5, args=m, stepping=rj.Fixed(jnp.asarray(n), "rk4"))
        errs.append(float(jnp.max(jnp.abs(out.y1 - ref.y1))))
    assert errs[1] < 1e-4 and 12 < errs[0] / errs[1] < 20, errs  # fourth order


@pytest.mark.parametrize("name,cls", [("dopri8", "Dopri8"), ("tsit5", "Tsit5"), ("dopri5", "Dopri5")])
def test_fixed_step_tableaux_are_diffraxs(name, cls):
    """The fixed path's own copy of the Butcher tableaux equals diffrax's, entry by entry."""
    from rattlejax._tableaux import TABLEAUX

    tab = getattr(diffrax, cls).tableau
    c, a, b = TABLEAUX[name]
    assert np.array_equal(c, np.asarray(tab.c)) and np.array_equal(b, np.asarray(tab.b_sol))
    assert len(a) == len(tab.a_lower) and all(np.array_equal(x, np.asarray(y)) for x, y in zip(a, tab.a_lower))


def test_fixed_steps_trace_without_diffrax(paper1):
    """A fixed-step solve needs no diffrax (its import costs about 1.5 s of a first run)."""
    import subprocess
    import sys

    code = (
        "import sys, jax.numpy as jnp, rattlejax as rj\n"
        "m = rj.Model(rj.PRESETS['paper-I'], rj.Sinusoid(3.0, 19.0))\n"
        "out = rj.integrate(rj.upright_state(), t1=0.1, args=m, stepping=rj.Fixed(jnp.asarray(40), 'dopri8'))\n"
        "print(int(out.status), out.result, 'diffrax' in sys.modules)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["0", "None", "False"], r.stdout


def test_fixed_save_times_snap_to_grid(paper1):
    m = rj.Model(paper1, rj.Sinusoid(3.0, 19.0))
    out = rj.integrate(
        rj.upright_state(),
        t1=0.1,
        args=m,
        stepping=rj.Fixed(jnp.asarray(10), "rk4"),
        ts=jnp.array([0.025, 0.1]),
        save_fn=lambda t, y, a: rj.spin_rate(y),
    )
    np.testing.assert_allclose(np.asarray(out.ts), [0.03, 0.1], rtol=1e-12)  # first grid point at or after
    assert float(out.ys[1]) == float(rj.spin_rate(out.y1))


def test_nonfinite_state_is_a_status_not_an_exception(paper1):
    m = rj.Model(paper1, rj.Sinusoid(3.0, 19.0))
    y0 = rj.upright_state().at[0].set(jnp.nan)
    for stepping in (rj.Fixed(jnp.asarray(4), "rk4"), rj.Adaptive(1e-8, 1e-10)):
        out = rj.integrate(y0, t1=0.01, args=m, stepping=stepping, max_steps=100)
        assert rj.STATUS_MEANINGS[int(out.status)] != "successful"


@pytest.mark.parametrize("method", ["dopri8", "rk4"])
def test_component_path_equals_generic_path(paper1, method):
    """`vector_field` runs on the fixed path in component form (`COMPONENT_FIELDS`, one
    cosine and sine per step for the sinusoid); any other callable runs stacked. Both give
    the same trajectory, extrema and window mean to round-off, batched or not."""
    y0 = rj.upright_state()
    assert rj.vector_field in _integrate.COMPONENT_FIELDS

    def run(field, freq):
        m = rj.Model(paper1, rj.Sinusoid(3.0, freq, 0.4), rj.paper_drag())
        out = _integrate.integrate(
            y0,
            t1=1.0,
            args=m,
            stepping=_integrate.Fixed(jnp.asarray(480), method),
            field=field,
            ts=jnp.array([0.25, 0.5]),
            extrema=_integrate.Extrema(lambda t, y, a, dy: jnp.stack([y[0], dy[0]]), ("max", "min")),
            window_mean=_integrate.WindowMean(lambda t, y, a: rj.spin_rate(y), jnp.array([0.5, 1.0])),
        )
        return out.y1, out.ys, out.extrema, out.window_mean

    def generic(t, y, m):
        return rj.vector_field(t, y, m)

    freqs = jnp.array([7.0, 19.0, 31.0])
    a = jax.jit(jax.vmap(lambda f: run(rj.vector_field, f)))(freqs)
    b = jax.jit(jax.vmap(lambda f: run(generic, f)))(freqs)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-11, atol=1e-12 * float(np.max(np.abs(y))))
    one = run(rj.vector_field, 19.0)
    np.testing.assert_allclose(np.asarray(one[0]), np.asarray(a[0][1]), rtol=1e-12, atol=1e-14)
