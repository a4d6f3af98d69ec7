"""Extended state: attitude, heading, spin angle, ground track (rattlejax/_attitude.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import rattlejax as rj
from rattlejax._dynamics import _cross

# One save-grid length and one model structure (a Sinusoid base, amplitude 0 for a fixed
# platform) for every extended solve, so the module compiles the solver once.
N = 2001


def fixed(body):
    return rj.Model(body, rj.Sinusoid(0.0, 19.0))


@pytest.fixture(scope="module")
def reversal(paper1):
    """Paper's spin reversal (conservative, w3 = -5 rad/s), 1.5 s: the 6-state and extended runs."""
    model = fixed(paper1)
    y0 = rj.upright_state(omega=(0.0, 0.0, -5.0))
    ts = jnp.linspace(0.0, 1.5, N)
    return model, rj.simulate(model, y0, 1.5, ts=ts), rj.simulate_attitude(model, y0, 1.5, ts=ts), y0, ts


@pytest.fixture(scope="module")
def resonance(paper1):
    """paper-I on the platform at 19 Hz, 3 m/s^2, saved densely (dt = 2e-4 s) over 0.4 s."""
    model = rj.Model(paper1, rj.Sinusoid(3.0, 19.0))
    ts = jnp.linspace(0.0, 0.4, N)
    return model, rj.simulate_attitude(model, rj.upright_state(), 0.4, ts=ts, contact0=(0.003, -0.001))


def test_extended_wu_equal_six_state(reversal):
    model, sol6, sol, y0, ts = reversal
    # the run passes through the reversal (spin -5 -> +5), so errors have been amplified
    assert float(sol6.spin[0]) < -4.9 and float(sol6.spin[-1]) > 4.9
    np.testing.assert_allclose(sol.ys, sol6.ys, rtol=0, atol=1e-7)
    # controlling the error on (w, u) only reproduces simulate's steps, hence its states to rounding
    core = rj.simulate_attitude(model, y0, 1.5, ts=ts, error_control="core")
    assert int(core.stats["num_steps"]) == int(sol6.stats["num_steps"])
    np.testing.assert_allclose(core.ys, sol6.ys, rtol=0, atol=1e-10)
    np.testing.assert_allclose(sol.spin, sol6.spin, rtol=0, atol=1e-7)


def test_attitude_orthonormal(reversal, resonance):
    for sol in (reversal[2], resonance[1]):
        err = np.asarray(sol.orthonormality_error)
        assert err[0] < 1e-14
        assert np.max(err) < 1e-9
        R = np.asarray(sol.attitude)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)  # a rotation, not a reflection


def test_pure_upright_spin_contact_fixed_heading_at_spin_rate(paper1):
    n = 7.0  # rad/s: 14 rad in 2 s, the heading wraps twice
    y0 = rj.upright_state(tilt=(0.0, 0.0), omega=(0.0, 0.0, n))
    ts = jnp.linspace(0.0, 2.0, N)
    sol = rj.simulate_attitude(fixed(paper1), y0, 2.0, ts=ts, heading0=0.3, contact0=(0.01, -0.02))
    np.testing.assert_allclose(sol.contact_xy(paper1), np.tile([0.01, -0.02], (N, 1)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(sol.com_xy, np.tile([0.01, -0.02], (N, 1)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(sol.heading, 0.3 + n * np.asarray(ts), rtol=0, atol=1e-8)
    np.testing.assert_allclose(sol.spin_angle, n * np.asarray(ts), rtol=0, atol=1e-8)
    np.testing.assert_allclose(sol.com_height(paper1), paper1.com_height, rtol=1e-14)


def test_heading_rate_equals_spin_rate_on_average(paper1):
    # stable spin direction, tilted: the body rocks while it spins, so the heading rate
    # oscillates about the spin rate (n = psi' - roll' sin(pitch)) but agrees on average
    y0 = rj.upright_state(tilt=(0.03, -0.02), omega=(0.0, 0.0, 5.0))
    ts = jnp.linspace(0.0, 4.0, N)
    sol = rj.simulate_attitude(fixed(paper1), y0, 4.0, ts=ts)
    psi, phi, n = np.asarray(sol.heading), np.asarray(sol.spin_angle), np.asarray(sol.spin)
    assert np.all(n > 4.0)  # steadily spinning
    mean_heading_rate = (psi[-1] - psi[0]) / 4.0
    mean_spin = phi[-1] / 4.0
    assert abs(mean_heading_rate - mean_spin) < 2e-3 * mean_spin
    # instantaneous rates do differ (rocking): the test above is not trivially satisfied
    dpsi = np.gradient(psi, np.asarray(ts))
    assert np.max(np.abs(dpsi - n)) > 1e-3
    # the difference stays bounded (no drift of order the spin angle)
    assert np.max(np.abs(psi - psi[0] - phi)) < 0.05


def test_contact_point_rolls_with_body_frame_velocity(resonance, paper1):
    """Contact-point velocity on the platform, by finite differences of the integrated
    track, equals R r' (the rate of change of the body-frame contact vector, rotated)."""
    model, sol = resonance
    ts = np.asarray(sol.ts)
    c = np.asarray(sol.contact_xy(paper1))
    dt = ts[1] - ts[0]
    vel_fd = (c[2:] - c[:-2]) / (2 * dt)
    w, u = sol.w, sol.u

    def rdot(u, w):
        return jax.jvp(lambda uu: rj.contact_vector(uu, paper1), (u,), (_cross(u, w),))[1]

    rd = np.asarray(jax.vmap(rdot)(u, w))
    x1, y1 = np.asarray(sol.x1), np.asarray(sol.y1)
    vel = np.stack([np.sum(x1 * rd, -1), np.sum(y1 * rd, -1)], -1)[1:-1]
    scale = np.max(np.abs(vel))
    assert scale > 1e-3  # the contact point really moves (m/s)
    np.testing.assert_allclose(vel_fd, vel, rtol=0, atol=1e-4 * scale)
    np.testing.assert_allclose(c[0], [0.003, -0.001], atol=1e-15)


def test_com_track_obeys_newton(resonance, paper1):
    """M d^2(X, Y)/dt^2 equals the horizontal part of the contact force (contact_force,
    computed from the dynamics, not from the track)."""
    model, sol = resonance
    ts = np.asarray(sol.ts)
    X = np.asarray(sol.com_xy)
    dt = ts[1] - ts[0]
    acc_fd = (X[2:] - 2 * X[1:-1] + X[:-2]) / dt**2
    f = np.asarray(jax.vmap(lambda t, y: rj.contact_force(t, y, model).force)(sol.ts, sol.ys))
    x1, y1 = np.asarray(sol.x1), np.asarray(sol.y1)
    fh = np.stack([np.sum(x1 * f, -1), np.sum(y1 * f, -1)], -1)[1:-1] / float(paper1.mass)
    scale = np.max(np.abs(fh))
    assert scale > 1.0  # m/s^2
    np.testing.assert_allclose(acc_fd, fh, rtol=0, atol=1e-4 * scale)


def test_attitude_vector_field_reuses_core(paper1):
    model = rj.Model(paper1, rj.Sinusoid(3.0, 19.0), rj.paper_drag())
    y0 = rj.upright_state(tilt=(0.05, -0.03), omega=(1.0, -2.0, 3.0))
    z0 = rj.attitude_state(y0, paper1, heading=0.7)
    dz = rj.attitude_vector_field(0.013, z0, model)
    np.testing.assert_array_equal(dz[:6], rj.vector_field(0.013, y0, model))
    assert float(dz[14]) == pytest.approx(float(rj.spin_rate(y0)), rel=1e-14)
    assert float(rj.heading_angle(z0[6:9], z0[9:12])) == pytest.approx(0.7, abs=1e-14)


def test_attitude_state_frame(paper1):
    y0 = rj.upright_state(tilt=(0.1, 0.2), omega=(0.0, 0.0, 1.0))
    z0 = np.asarray(rj.attitude_state(y0, paper1, heading=-2.0, contact=(0.5, 0.25)))
    R = np.stack([z0[6:9], z0[9:12], -z0[3:6]])
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
    r = np.asarray(rj.contact_vector(jnp.asarray(z0[3:6]), paper1))
    np.testing.assert_allclose(z0[12:14] + R[:2] @ r, [0.5, 0.25], atol=1e-15)


def test_bounding_radius():
    sq = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0], [1.0, 1.0]])
    r, c = rj.bounding_radius(sq)
    assert r == pytest.approx(np.sqrt(2.0), rel=1e-12)
    np.testing.assert_allclose(c, [1.0, 1.0], atol=1e-12)
    r0, _ = rj.bounding_radius(sq, (0.0, 0.0))
    assert r0 == pytest.approx(np.sqrt(8.0), rel=1e-14)
    # random cloud: every point inside, and the circle is minimal (no smaller circle found
    # by a brute-force search over centres)
    rng = np.random.default_rng(3)
    p = rng.normal(size=(400, 2)) * [1.0, 0.3]
    r, c = rj.bounding_radius(p)
    assert np.all(np.linalg.norm(p - c, axis=1) <= r * (1 + 1e-12))
    g = np.linspace(-0.5, 0.5, 41)
    cands = c + np.stack(np.meshgrid(g, g), -1).reshape(-1, 2) * 0.2
    best = np.min(np.max(np.linalg.norm(p[None] - cands[:, None], axis=-1), axis=-1))
    assert r <= best * (1 + 1e-12)
    with pytest.raises(ValueError, match="xy"):
        rj.bounding_radius(np.zeros((3, 3)))


def test_footprint_radius_at_rest(paper1):
    """A body at upright rest reaches exactly a1 from its contact point, whatever its heading."""
    ts = jnp.linspace(0.0, 0.1, N)
    for heading in (0.0, 0.4, 2.0):
        sol = rj.simulate_attitude(fixed(paper1), rj.upright_state(tilt=(0.0, 0.0)), 0.1, ts=ts, heading0=heading)
        assert rj.footprint_radius(sol, paper1) == pytest.approx(float(paper1.semi_axes[0]), rel=1e-5)


def test_ground_track_report_keys(reversal, paper1):
    rep = rj.ground_track_report(reversal[2], paper1)
    assert rep["contact_min_radius"] <= rep["contact_radius"] + 1e-15
    assert rep["footprint_radius"] >= float(paper1.semi_axes[0])
    assert rep["com_radius"] < rep["footprint_radius"]
    assert rep["final_spin"] > 4.9


def test_bad_input(paper1):
    model = fixed(paper1)
    y0 = rj.upright_state()
    with pytest.raises(ValueError, match="error_control"):
        rj.simulate_attitude(model, y0, 1.0, error_control="some")
    with pytest.raises(ValueError, match="contact"):
        rj.attitude_state(y0, paper1, contact=(0.0, np.nan))
    with pytest.raises(ValueError, match="heading"):
        rj.attitude_state(y0, paper1, heading=np.inf)
    with pytest.raises(ValueError, match="n_save"):
        rj.simulate_attitude(model, y0, 1.0, n_save=1)
    with pytest.raises(ValueError, match="b1"):
        rj.attitude_state(jnp.array([0.0, 0, 0, -1.0, 0, 0]), paper1)
    # the rolling model's attitude: a contact law that slips and flies is refused, not ignored
    hopping = rj.Model(paper1, rj.Sinusoid(15.0, 18.0), contact=rj.CoulombContact(0.5))
    with pytest.raises(ValueError, match="rolling model only.*CoulombContact.*use rattlejax.simulate"):
        rj.simulate_attitude(hopping, y0, 1.0)


def test_footprint_radius_brute_force():
    """Footprint of tilted bodies with a centre-of-mass offset, against the farthest of
    many surface points placed with the attitude (independent of the support function)."""
    import diffrax
    from conftest import random_body

    body = random_body(np.random.default_rng(7))
    assert abs(float(body.com_offset)) > 0
    states = [
        rj.attitude_state(rj.upright_state(tilt=t), body, heading=hd, contact=c)
        for t, hd, c in (
            ((0.2, -0.1), 0.3, (0.0, 0.0)),
            ((-0.3, 0.25), 2.0, (0.01, 0.0)),
            ((0.1, 0.4), -1.0, (0.0, -0.02)),
        )
    ]
    zs = jnp.stack(states)
    sol = rj.AttitudeSolution(jnp.arange(3.0), zs, {}, diffrax.RESULTS.successful)
    # Fibonacci sphere, scaled to the ellipsoid, centre at -h b3 from the COM
    k = np.arange(40000) + 0.5
    th, ph = np.arccos(1 - 2 * k / k.size), np.pi * (1 + 5**0.5) * k
    s = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1) * np.asarray(body.semi_axes)
    s[:, 2] -= float(body.com_offset)
    zs = np.asarray(zs)
    reach = max(np.max(np.linalg.norm(z[12:14] + np.stack([s @ z[6:9], s @ z[9:12]], -1), axis=1)) for z in zs)
    got = rj.footprint_radius(sol, body)
    assert got == pytest.approx(reach, rel=2e-4)
    assert got >= reach * (1 - 3e-5)  # both under-estimate; the direction sampling by <= a1 (pi/720)^2/2
