"""CoulombContact: slip, flight and impacts against closed forms and an independent
bouncing-ball computation; the rolling limit; the energy balance; event-time derivatives.

One compiled program per model structure: every model here has a `Sinusoid` base (zero
amplitude where the platform rests) and no drag, except the two paper-I runs, which share
a second program; every run saves `N_SAVE` points.
"""

import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

import rattlejax as rj
from rattlejax import _contact as C

N_SAVE = 201
G = 9.81


@pytest.fixture(autouse=True, scope="module")
def _drop_programs_after_module():
    """These programs are large (about 13,000 memory mappings) and no other module uses
    them: free them at the end (see conftest's `_bounded_memory_maps`)."""
    yield
    import gc

    jax.clear_caches()
    gc.collect()


def sphere(a=0.02, M=0.1):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return rj.Rattleback(
            mass=M, semi_axes=(a, a, a), principal_inertia=(0.4 * M * a * a,) * 3, delta=0.0, com_offset=0.0
        )


def run(model, y0, t1):
    """The hybrid integrator, traceable (for jvp), at simulate's default tolerances; every
    number traced, so that one program serves every test of the same model structure."""
    y0 = C.contact_state(y0, model.body) if jnp.shape(y0) == (6,) else y0
    ts = jnp.linspace(0.0, t1, N_SAVE)
    f = lambda x: jnp.asarray(x, jnp.float64)  # noqa: E731
    return C.run_jit(model, y0, f(0.0), f(t1), ts, f(1e-10), f(1e-12), f(1e-2), 200_000, 64)


def jvp_run(model, y0, t1, dmodel):
    """`run` and its derivative along `dmodel` (a model-shaped tangent): one program for
    every derivative test."""
    return jax.jvp(lambda m: run(m, y0, t1), (model,), (dmodel,))


def along(model, where):
    """A tangent that is 1 on the leaf `where(model)` and 0 elsewhere."""
    zero = jax.tree_util.tree_map(jnp.zeros_like, model)
    return eqx.tree_at(where, zero, jnp.ones(()))


REST = jnp.array([0.0, 0.0, 0.0, 0.0, 0.0, -1.0])


def test_the_rolling_force_is_the_rolling_model():
    """The Delassus form of the rolling contact (solve W F = -b, then Newton-Euler) gives
    the paper's rolling equations (rattlejax.vector_field) and contact force to round-off."""
    rng = np.random.default_rng(3)
    body = rj.PRESETS["paper-I"]
    model = rj.Model(body, rj.Sinusoid(3.0, 18.0), rj.paper_drag(), contact=rj.CoulombContact(0.5))
    for _ in range(5):
        u = rng.normal(size=3) * [0.2, 0.2, 1.0]
        u = -np.abs(u[2]) * 0 + u
        u = u / np.linalg.norm(u) * np.sign(-u[2])
        y6 = jnp.asarray(np.concatenate([rng.normal(size=3) * 5.0, u]))
        t = float(rng.uniform(0, 1))
        y = C.contact_state(y6, body)
        dy = C.field(t, y, (model, jnp.asarray(C.ROLLING)))
        ref = rj.vector_field(t, y6, model)
        np.testing.assert_allclose(dy[:6], ref, rtol=1e-10, atol=1e-10 * float(jnp.max(jnp.abs(ref))))
        loc = C._local(t, y, model)
        N = float(C._rolling_force(loc) @ loc.u)
        assert N == pytest.approx(float(rj.contact_force(t, y6, model).normal), rel=1e-10)


def test_a_sphere_launched_sliding_rolls_at_the_closed_form_time_and_speed():
    """v(t) = v0 - mu g t, omega = 5 mu g t / (2a): rolling from t = 2 v0 / (7 mu g) at 5 v0 / 7.
    The derivative of that time with respect to mu (through the located event) is -t/mu."""
    body = sphere()
    mu, v0 = 0.3, 0.5
    y0 = C.contact_state(REST, body, com_velocity=(v0, 0.0, 0.0))

    model = rj.Model(body, rj.Sinusoid(0.0, 1.0), None, contact=rj.CoulombContact(mu))
    tr, dtr = jvp_run(model, y0, 0.5, along(model, lambda m: m.contact.mu))
    t_roll, dt_dmu = tr.times[0], dtr.times[0]
    t_ref = 2 * v0 / (7 * mu * G)
    assert int(tr.count) == 1 and int(tr.from_mode[0]) == C.SLIPPING and int(tr.to_mode[0]) == C.ROLLING
    assert float(t_roll) == pytest.approx(t_ref, rel=1e-8)
    assert float(dt_dmu) == pytest.approx(-t_ref / mu, rel=1e-6)
    sol = C.solution_from_trace(model, jnp.linspace(0.0, 0.5, N_SAVE), tr, 200_000)
    np.testing.assert_allclose(sol.com_velocity[-1], [5 * v0 / 7, 0.0, 0.0], atol=1e-9)
    # the friction work is the kinetic energy lost, (1/2) M v0^2 (1 - 5/7) (to the stick
    # threshold: the last STICK_SPEED of slip ends in one step)
    assert float(sol.work["friction"][-1]) == pytest.approx(-0.5 * 0.1 * v0**2 * (2 / 7), rel=1e-7)
    assert float(jnp.max(jnp.abs(sol.energy_balance))) < 1e-14


def test_a_resting_body_leaves_the_platform_where_apparent_gravity_turns_negative():
    """g + A cos(2 pi f t) = 0 first at t = arccos(-g/A) / (2 pi f), for the paper-I body
    at rest; and d t / d A from the event's implicit derivative."""
    body = rj.PRESETS["paper-I"]
    f = 5.0

    A = 2.0 * G
    model = rj.Model(body, rj.Sinusoid(A, f), None, contact=rj.CoulombContact(0.5))
    y0 = C.contact_state(REST, body)
    tr, dtr = jvp_run(model, y0, 0.1, along(model, lambda m: m.base.accel_amplitude))
    t_l, dt_dA = tr.first_lift_off, dtr.first_lift_off
    assert [int(tr.from_mode[0]), int(tr.to_mode[0])] == [C.ROLLING, C.FLIGHT]
    w = 2 * np.pi * f
    t_ref = np.arccos(-G / A) / w
    dref = -1.0 / np.sqrt(1 - (G / A) ** 2) * (G / A**2) / w
    assert float(t_l) == pytest.approx(t_ref, rel=1e-9)
    assert float(dt_dA) == pytest.approx(dref, rel=1e-6)


def bouncing_ball(A, f, e, t1, a):
    """Impact times of a ball on the platform z_p = -(A/w^2) cos(w t), by root-finding of
    ballistic flight in the laboratory frame (independent of rattlejax)."""
    w = 2 * np.pi * f
    p = lambda t: -(A / w**2) * np.cos(w * t)  # noqa: E731
    pd = lambda t: (A / w) * np.sin(w * t)  # noqa: E731

    def next_lift(t):  # resting on the platform from t: leaves when g + A cos(w t) turns negative
        if G + A * np.cos(w * t) < 0:
            return t
        ph = np.arccos(-G / A)
        k = np.ceil((w * t - ph) / (2 * np.pi))
        return (ph + 2 * np.pi * k) / w

    t, z, v = next_lift(0.0), None, None
    z, v = p(t) + a, pd(t)
    hits = []
    while t < t1:
        gap = lambda s, t=t, z=z, v=v: z + v * (s - t) - 0.5 * G * (s - t) ** 2 - a - p(s)  # noqa: E731
        grid = t + np.arange(1, 200_000) * 1e-5
        vals = gap(grid)
        k = int(np.argmax(vals <= 0))
        if k == 0:  # the bounces have become too small to resolve here: stop the reference
            break
        ti = brentq(gap, grid[k - 1], grid[k], xtol=1e-15, rtol=1e-15)
        if ti > t1:
            break
        hits.append(ti)
        vi = v - G * (ti - t)
        vrel = vi - pd(ti)
        if e == 0:
            t = next_lift(ti)
            z, v = p(t) + a, pd(t)
        else:
            t, z, v = ti, p(ti) + a, pd(ti) - e * vrel
    return np.array(hits)


@pytest.mark.parametrize("e", [0.0, 0.5])
def test_a_ball_on_a_shaking_platform_is_the_bouncing_ball_map(e):
    a = 0.02
    A, f, t1 = 1.5 * G, 5.0, 0.8
    ref = bouncing_ball(A, f, e, t1, a)
    model = rj.Model(sphere(a), rj.Sinusoid(A, f), None, contact=rj.CoulombContact(0.3, e))
    tr = run(model, C.contact_state(REST, model.body), t1)
    got = np.asarray(tr.impact_times[: int(tr.impacts)])
    # e = 0: one landing per platform cycle; e = 0.5: a chattering sequence (the reference
    # stops where flights become shorter than 1e-5 s)
    assert len(ref) >= (4 if e == 0 else 12)
    assert len(got) >= len(ref)
    np.testing.assert_allclose(got[: len(ref)], ref, rtol=0, atol=1e-8)


@pytest.fixture(scope="module")
def paper_model():
    def make(A, f, mu, e=0.0):
        return rj.Model(rj.PRESETS["paper-I"], rj.Sinusoid(A, f), rj.paper_drag(), contact=rj.CoulombContact(mu, e))

    return make


def test_enough_friction_below_g_is_the_rolling_model(paper_model):
    """mu = 10 at 3 m/s^2: never slips or lifts, and the motion is the rolling model's."""
    model = paper_model(3.0, 18.0, 10.0)
    y0 = rj.upright_state(omega=(0.0, 0.0, -3.0))
    sol = rj.simulate(model, y0, 1.0, n_save=N_SAVE)
    ref = rj.simulate(rj.Model(model.body, model.base, model.drag), y0, 1.0, n_save=N_SAVE)
    assert sol.transitions == [] and int(sol.impacts) == 0
    assert np.all(sol.mode_names == "rolling")
    np.testing.assert_allclose(sol.ys, ref.ys, atol=1e-7)
    np.testing.assert_allclose(
        sol.normal_force, jax.vmap(lambda t, y: rj.contact_force(t, y, model).normal)(ref.ts, ref.ys), rtol=1e-6
    )


def test_a_hopping_rattleback_closes_its_energy_balance(paper_model):
    """15 m/s^2 (1.5 g): slip, flight and impacts; the energy change equals the work of
    friction, drag, platform and impacts to round-off at every save time."""
    model = paper_model(15.0, 18.0, 0.5, 0.3)
    sol = rj.simulate(model, rj.upright_state(), 0.3, n_save=N_SAVE)
    seen = {m for _, a, b in sol.transitions for m in (a, b)}
    assert seen == {"rolling", "slipping", "flight"}
    assert int(sol.impacts) > 0 and float(sol.first_lift_off) < 0.03 and float(sol.first_slip) < 0.03
    assert float(jnp.sum(sol.mode_time)) == pytest.approx(0.3, rel=1e-12)
    scale = float(jnp.max(jnp.abs(sol.work["platform"])))
    assert float(jnp.max(jnp.abs(sol.energy_balance))) < 1e-9 * scale
    # the normal force vanishes in flight and is positive in contact
    fl = sol.mode == C.FLIGHT
    assert np.all(np.asarray(sol.normal_force)[np.asarray(fl)] == 0)
    assert np.all(np.asarray(sol.normal_force)[~np.asarray(fl)] > 0)


def test_slips_that_start_from_rest_and_come_to_rest_do_not_stall(paper_model):
    """1.2 g, 18 Hz, mu = 1: over 2 s, 33 slips start from rolling and end in it or in flight
    (65 mode changes into or out of slipping).
    At zero slip the equation of the slip direction is stiff (its relaxation rate grows as
    1 / slip speed), which an explicit step cannot follow: the run ends at t1 in a few
    thousand steps all the same (it stopped at its step limit, 200,000 steps, at 1.46 s when
    the slip direction followed the slip velocity down to 1e-13 m/s), and it agrees with a
    run at a 100 times tighter tolerance."""
    model = paper_model(1.2 * G, 18.0, 1.0)
    kw = dict(n_save=N_SAVE, max_steps=20_000)
    sol = rj.simulate(model, rj.upright_state(), 2.0, rtol=1e-8, atol=1e-10, **kw)
    ref = rj.simulate(model, rj.upright_state(), 2.0, rtol=1e-10, atol=1e-12, **kw)
    assert int(sol.result) == 0 and int(ref.result) == 0
    assert sol.stats["num_steps"] < 10_000
    changes = sum(1 for _, a, b in sol.transitions if "slipping" in (a, b))
    assert changes > 40
    np.testing.assert_allclose(np.asarray(sol.spin)[-1], np.asarray(ref.spin)[-1], rtol=1e-3)


def test_random_bodies_hop_to_the_end_and_close_their_energy_balance(rng):
    """Three random admissible bodies (not presets: mass 0.1 g - 100 g, semi-axes 1-8 cm,
    random skew and centre-of-mass offset) at 1.5 g and 18 Hz, mu = 0.5, e = 0.3: each run
    reaches t1, goes through all three modes, and its energy change equals the work of
    friction, drag, platform and impacts to round-off; the normal force is zero in flight
    and positive in contact. The same program as the paper-I runs (the body's numbers are
    traced)."""
    from conftest import random_body

    for _ in range(3):
        body = random_body(rng)
        model = rj.Model(body, rj.Sinusoid(15.0, 18.0), rj.paper_drag(), contact=rj.CoulombContact(0.5, 0.3))
        sol = rj.simulate(model, rj.upright_state(), 0.3, n_save=N_SAVE, throw=False)
        assert int(sol.result) == 0, (body, sol.stats)
        seen = {m for _, a, b in sol.transitions for m in (a, b)}
        assert seen == {"rolling", "slipping", "flight"}, (body, seen)
        scale = float(jnp.max(jnp.abs(sol.work["platform"])))
        assert float(jnp.max(jnp.abs(sol.energy_balance))) < 1e-9 * scale
        fl = np.asarray(sol.mode == C.FLIGHT)
        assert np.all(np.asarray(sol.normal_force)[fl] == 0)
        assert np.all(np.asarray(sol.normal_force)[~fl] > 0)


def test_bad_contact_input_names_the_parameter():
    body = rj.PRESETS["paper-I"]
    y0 = rj.upright_state()
    with pytest.raises(ValueError, match="mu must be finite and >= 0"):
        rj.simulate(rj.Model(body, contact=rj.CoulombContact(-0.1)), y0, 1.0)
    with pytest.raises(ValueError, match=r"restitution must be in \[0, 1\]"):
        rj.simulate(rj.Model(body, contact=rj.CoulombContact(0.5, 1.5)), y0, 1.0)
    with pytest.raises(ValueError, match="shape \\(19,\\)"):
        rj.simulate(rj.Model(body, contact=rj.CoulombContact(0.5)), jnp.zeros(7), 1.0)
    with pytest.raises(ValueError, match="solver does not apply"):
        import diffrax

        rj.simulate(rj.Model(body, contact=rj.CoulombContact(0.5)), y0, 1.0, solver=diffrax.Tsit5())
    with pytest.raises(ValueError, match="above g, use rattlejax.CoulombContact"):
        rj.simulate(rj.Model(body, rj.Sinusoid(12.0, 18.0)), y0, 1.0)
    with pytest.raises(TypeError, match="contact must be"):
        rj.simulate(rj.Model(body, contact="coulomb"), y0, 1.0)


def test_a_slip_into_the_painleve_paradox_is_reported(paper_model):
    """mu = 10 at 2 g, 22 Hz: a slip reaches the Painleve paradox at 0.16 s (the slipping
    contact's normal mobility u . W (u - mu s) goes to zero, its normal force diverges); the
    run stops there with a message that says so instead of taking ever smaller steps to
    max_steps."""
    model = paper_model(20.0, 22.0, 10.0)
    with pytest.raises(RuntimeError, match="step size fell below its minimum.*the slip reached the Painleve paradox"):
        rj.simulate(model, rj.upright_state(), 0.5, n_save=N_SAVE, dtmax=0.1 / 18, max_steps=100_000)
