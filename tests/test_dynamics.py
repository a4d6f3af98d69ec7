"""The vector field against an independent Newton-Euler formulation, and its observables."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import random_body

import rattlejax as rj


def random_state(rng, spin=3.0):
    w = rng.normal(size=3) * spin
    u = rng.normal(size=3) * 0.3 + np.array([0.0, 0.0, -1.0])
    return jnp.asarray(np.concatenate([w, u / np.linalg.norm(u)]))


def newton_euler(t, y, model):
    """Independent formulation: unknowns (w', f) from a 6x6 linear system.

    Angular momentum about the centre of mass, I w' + w x I w = r x f + tau_d, and
    Newton's law M dv/dt = f + f_d - M g_app u with the no-slip constraint
    dv/dt = r x w' - w x r' - w x (w x r); r' is computed by autodiff (jvp of the
    contact vector along u' = u x w), not from the paper's hand formula.
    """
    body = model.body
    w, u = np.asarray(y[:3]), np.asarray(y[3:])
    udot = np.cross(u, w)
    r, rdot = jax.jvp(lambda uu: rj.contact_vector(uu, body), (jnp.asarray(u),), (jnp.asarray(udot),))
    r, rdot = np.asarray(r), np.asarray(rdot)
    v = np.cross(r, w)
    if model.drag is not None:
        f_d, tau_d = (np.asarray(x) for x in model.drag(jnp.asarray(w), jnp.asarray(u), jnp.asarray(v)))
    else:
        f_d, tau_d = np.zeros(3), np.zeros(3)
    I = np.asarray(body.inertia_matrix)
    M = float(body.mass)
    R = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])  # [r x]
    A = np.zeros((6, 6))
    A[:3, :3] = I
    A[:3, 3:] = -R
    A[3:, :3] = M * R
    A[3:, 3:] = -np.eye(3)
    g_app = float(model.g_app(t))
    b = np.concatenate(
        [
            tau_d - np.cross(w, I @ w),
            M * (np.cross(w, rdot) + np.cross(w, np.cross(w, r))) + f_d - M * g_app * u,
        ]
    )
    x = np.linalg.solve(A, b)
    return np.concatenate([x[:3], udot]), x[3:]


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("dissipative", [False, True])
def test_vector_field_matches_newton_euler(seed, dissipative):
    rng = np.random.default_rng(seed)
    body = random_body(rng)
    drag = None
    if dissipative:
        drag = rj.Dissipations(
            (
                rj.QuadraticDrag(rng.uniform(0, 1e-2, 3), rng.uniform(0, 1e-9, 3)),
                rj.SpinLoad(rng.uniform(0, 1e-8)),
                rj.ViscousTorque(rng.uniform(0, 1e-8, 3)),
            )
        )
    model = rj.Model(body, base=rj.Sinusoid(3.0, 17.0), drag=drag)
    for _ in range(5):
        y = random_state(rng)
        t = rng.uniform(0, 1)
        ref, f_ref = newton_euler(t, y, model)
        got = np.asarray(rj.vector_field(t, y, model))
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9 * np.max(np.abs(ref)))
        cf = rj.contact_force(t, y, model)
        np.testing.assert_allclose(np.asarray(cf.force), f_ref, rtol=1e-8, atol=1e-10 * np.max(np.abs(f_ref)))


def test_paper_rdot_formula_matches_autodiff(rng):
    """The hand derivative of r (paper eq. rdotdef) equals the autodiff one."""
    from rattlejax._dynamics import _kinematics

    body = random_body(rng)
    y = random_state(rng)
    _, u, r, rdot, udot, _ = _kinematics(y, body)
    _, rdot_ad = jax.jvp(lambda uu: rj.contact_vector(uu, body), (u,), (udot,))
    np.testing.assert_allclose(rdot, rdot_ad, rtol=1e-12, atol=1e-15)


def test_contact_point_lies_on_surface_with_normal_u(rng):
    body = random_body(rng)
    y = random_state(rng)
    u = y[3:]
    p = rj.contact_vector(u, body) + jnp.array([0, 0, 1.0]) * body.com_offset  # from ellipsoid centre
    a = body.semi_axes
    assert abs(float(jnp.sum((p / a) ** 2)) - 1) < 1e-12
    grad = p / a**2  # outward normal at p, must be antiparallel to u (contact below)
    cosang = jnp.dot(grad, u) / jnp.linalg.norm(grad)
    assert float(cosang) == pytest.approx(-1.0, abs=1e-12)


def test_upright_observables(paper1):
    model = rj.Model(paper1)
    y = jnp.array([0.0, 0.0, 2.0, 0.0, 0.0, -1.0])
    assert float(rj.spin_rate(y)) == pytest.approx(2.0)
    assert float(rj.com_height(y, paper1)) == pytest.approx(float(paper1.semi_axes[2]))
    cf = rj.contact_force(0.0, y, model)
    M = float(paper1.mass)
    assert float(cf.normal) == pytest.approx(M * 9.81, rel=1e-12)
    assert float(cf.friction_demand) == pytest.approx(0.0, abs=1e-12)
    E = float(rj.energy(y, model))
    assert E == pytest.approx(0.5 * float(paper1.principal_inertia[2]) * 4 + M * 9.81 * float(paper1.semi_axes[2]))


def test_lift_off_flagged(paper1):
    """Apparent gravity below zero: the platform pulls away, the normal force turns negative."""
    model = rj.Model(paper1, base=rj.Sinusoid(15.0, 10.0))
    y = jnp.array([0.0, 0.0, 0.0, 0.0, 0.0, -1.0])
    cf = rj.contact_force(0.5 / 10.0, y, model)  # cos = -1: g_app = 9.81 - 15 < 0
    assert bool(cf.lift_off) and float(cf.normal) < 0 and np.isinf(float(cf.friction_demand))


def test_energy_rate_equals_injected_plus_dissipated(rng):
    """dE/dt along the flow (by jvp) = injected + dissipated power, at random states."""
    body = random_body(rng)
    model = rj.Model(
        body, base=rj.Sinusoid(2.0, 13.0), drag=rj.Dissipations((rj.SpinLoad(1e-7), rj.QuadraticDrag(1e-3, 1e-9)))
    )
    for _ in range(3):
        y = random_state(rng)
        t = 0.37
        dy = rj.vector_field(t, y, model)
        _, dE = jax.jvp(lambda yy: rj.energy(yy, model), (y,), (dy,))
        expect = rj.injected_power(t, y, model) + rj.dissipated_power(y, model)
        assert float(dE) == pytest.approx(float(expect), rel=1e-9, abs=1e-12 * abs(float(rj.energy(y, model))))


def test_vector_field_is_jittable_vmappable_differentiable(paper1):
    model = rj.Model(paper1)
    ys = jnp.stack([jnp.array([0.1, 0.2, 0.3, 0.02, 0.02, -0.9996])] * 4)
    out = jax.jit(jax.vmap(rj.vector_field, (None, 0, None)))(0.0, ys, model)
    assert out.shape == (4, 6) and bool(jnp.all(jnp.isfinite(out)))
    g = jax.grad(
        lambda d: rj.vector_field(0.0, ys[0], rj.Model(rj.Rattleback.solid_ellipsoid(7e-4, paper1.semi_axes, d)))[1]
    )(0.16)
    assert np.isfinite(float(g))


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("dissipative", [False, True])
def test_component_field_equals_vector_field(seed, dissipative):
    """The fixed-step loop's component form (with and without stage barriers, with the
    excitation evaluated per stage by `at_stages`) is `vector_field` to round-off."""
    from rattlejax import _dynamics

    rng = np.random.default_rng(100 + seed)
    body = random_body(rng)
    drag = None
    if dissipative:
        drag = rj.Dissipations(
            (rj.QuadraticDrag(rng.uniform(0, 1e-2, 3), rng.uniform(0, 1e-9, 3)), rj.SpinLoad(rng.uniform(0, 1e-8)))
        )
    model = rj.Model(body, base=rj.Sinusoid(rng.uniform(0, 5), rng.uniform(1, 40), rng.uniform(-3, 3)), drag=drag)
    p = _dynamics.prepare(model)
    dt, offsets = 1e-3, (0.0, 0.25, 0.5, 1.0)
    table = _dynamics.stage_table(p, dt, offsets)
    for _ in range(5):
        y = random_state(rng)
        t = rng.uniform(0, 2)
        ps = _dynamics.at_stages(p, t, dt, offsets, table)
        for c, pc in zip(offsets, ps):
            ref = np.asarray(rj.vector_field(t + c * dt, y, model))
            scale = np.max(np.abs(ref))
            for stage in (_dynamics.direct_stage, lambda fn, *a: jax.jit(fn)(*a)):
                got = np.array(_dynamics.field_components(t + c * dt, tuple(y), pc, stage))
                np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-13 * scale)
