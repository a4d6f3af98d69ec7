"""Inertia parametrisations: corrected paper matrix, solid ellipsoid, full tensor."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import rattlejax as rj


def test_inertia_matrix_is_rotated_principal_tensor():
    """The corrected eq. matrix equals R diag(I11, I22, I33) R^T with R a rotation by delta about b3."""
    J = np.array([1.0, 3.0, 3.5])
    d = 0.3
    body = rj.Rattleback(1.0, (3, 2, 1), J, d)
    c, s = np.cos(d), np.sin(d)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    # The paper's I12 = (I11 - I22) sin(2 delta) / 2 fixes the sense of the rotation: the
    # principal axis of I11 is (cos delta, sin delta, 0) in body axes.
    expect = R @ np.diag(J) @ R.T
    np.testing.assert_allclose(np.asarray(body.inertia_matrix) @ R[:, 0], J[0] * R[:, 0], rtol=1e-14)
    np.testing.assert_allclose(np.asarray(body.inertia_matrix), expect, rtol=1e-14)
    I = np.asarray(body.inertia_matrix)
    assert I[1, 1] == pytest.approx(J[0] * s**2 + J[1] * c**2)  # paper typo corrected
    assert I[2, 2] == pytest.approx(J[2])  # paper prints 1
    np.testing.assert_allclose(np.sort(np.linalg.eigvalsh(I)), np.sort(J), rtol=1e-13)


def test_solid_ellipsoid_moments():
    body = rj.Rattleback.solid_ellipsoid(2.0, (3.0, 2.0, 1.0), 0.0)
    np.testing.assert_allclose(np.asarray(body.principal_inertia), [2 * 5 / 5, 2 * 10 / 5, 2 * 13 / 5])


@pytest.mark.parametrize("delta", [0.0, 0.1638, -0.4, 0.7])
def test_from_inertia_tensor_roundtrip(delta):
    body = rj.Rattleback.solid_ellipsoid(7e-4, (0.047, 0.0104, 0.00997), delta)
    again = rj.Rattleback.from_inertia_tensor(7e-4, body.semi_axes, body.inertia_matrix)
    np.testing.assert_allclose(
        np.asarray(again.inertia_matrix), np.asarray(body.inertia_matrix), rtol=1e-12, atol=1e-22
    )
    assert abs(float(again.delta)) <= np.pi / 4 + 1e-12


def test_from_inertia_tensor_kane_levinson_form():
    """Kane & Levinson give A, B, C and a product D; the tensor is reproduced exactly."""
    A, B, C, D = 2.0e-4, 1.6e-3, 1.7e-3, -1.6e-5
    T = np.array([[A, D, 0], [D, B, 0], [0, 0, C]])
    body = rj.Rattleback.from_inertia_tensor(1.0, (0.2, 0.03, 0.02), T)
    np.testing.assert_allclose(np.asarray(body.inertia_matrix), T, rtol=1e-12, atol=1e-20)
    with pytest.raises(ValueError, match=r"inertia\[0, 2\]"):
        rj.Rattleback.from_inertia_tensor(1.0, (0.2, 0.03, 0.02), T + np.array([[0, 0, 1e-5], [0, 0, 0], [1e-5, 0, 0]]))
    with pytest.raises(ValueError, match="symmetric"):
        rj.Rattleback.from_inertia_tensor(1.0, (0.2, 0.03, 0.02), T + np.array([[0, 1e-5, 0], [0, 0, 0], [0, 0, 0]]))


def test_batched_body_vmaps():
    bodies = jax.vmap(lambda a1: rj.Rattleback.solid_ellipsoid(7e-4, jnp.array([a1, 0.0104, 0.00997]), 0.16))(
        jnp.linspace(0.03, 0.06, 4)
    )
    assert bodies.semi_axes.shape == (4, 3) and bodies.inertia_matrix.shape == (4, 3, 3)
    assert bodies.radii_of_curvature.shape == (4, 2)


def test_paper1_preset_geometry(paper1):
    """paper-I: its a2, a3 round to the table's 1.0e-2 m (two significant digits)."""
    a = np.asarray(paper1.semi_axes)
    assert round(a[1], 3) == 0.010 and round(a[2], 3) == 0.010
    rho = np.asarray(paper1.radii_of_curvature)
    assert np.all(rho > float(paper1.com_height))


def test_batch_fields_given_once_are_broadcast():
    """A batch needs its batch axes only on the fields that vary; the others are shared (and vmap)."""
    masses = jnp.array([7e-4, 8e-4, 9e-4])
    body = rj.Rattleback.solid_ellipsoid(masses, (0.047, 0.0104, 0.00997), 0.16)  # axes, delta and h shared
    assert body.mass.shape == (3,) and body.semi_axes.shape == (3, 3) and body.delta.shape == (3,)
    assert body.com_offset.shape == (3,)
    h = jax.vmap(lambda b: b.com_height)(body)
    np.testing.assert_allclose(np.asarray(h), 0.00997)
    one = rj.Rattleback.solid_ellipsoid(8e-4, (0.047, 0.0104, 0.00997), 0.16)
    np.testing.assert_allclose(np.asarray(body.principal_inertia[1]), np.asarray(one.principal_inertia), rtol=1e-15)


def test_body_fields_must_fit_together():
    with pytest.raises(ValueError, match="must not be empty"):
        rj.Rattleback([], (0.047, 0.0104, 0.00997), (1e-7, 1e-7, 1e-7), 0.16)
    with pytest.raises(ValueError, match=r"same shape, got shapes mass \(2,\).*delta \(3,\)"):
        rj.Rattleback([7e-4, 8e-4], (0.047, 0.0104, 0.00997), (1e-7, 1e-7, 1e-7), [0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match=r"semi_axes must have shape \(3,\)"):
        rj.Rattleback.solid_ellipsoid(7e-4, (0.047, 0.0104), 0.16)


def test_a_body_prints_its_values_with_units():
    """`repr(body)` gives the numbers (and evaluates back to the same body), `print(body)`
    one line per field with its unit; a model prints its values too; under `jit` the
    shapes (no concrete value there)."""
    body = rj.PRESETS["paper-I"]
    text = repr(body)
    assert "0.0007" in text and "0.1638" in text and "f64[" not in text
    again = eval(text, {"Rattleback": rj.Rattleback})  # noqa: S307 - our own repr
    for k in ("mass", "semi_axes", "principal_inertia", "delta", "com_offset"):
        np.testing.assert_array_equal(getattr(again, k), getattr(body, k))
    shown = str(body).splitlines()
    assert shown[0] == "Rattleback"
    assert shown[1].split() == ["mass", "=", "0.0007", "kg"]
    assert shown[3].endswith("kg m^2") and shown[4].endswith("rad")
    model = rj.Model(body, rj.Sinusoid(3.0, 18.0))
    assert "freq_hz=Array(18." in repr(model) and "f64[" not in repr(model)
    seen = []
    jax.jit(lambda b: seen.append((repr(b), str(b))) or b.mass)(body)
    assert "mass=f64[]" in seen[0][0] and "mass=f64[]" in seen[0][1]
    batch = rj.Rattleback([0.1, 0.2], (0.08, 0.02, 0.012), (1e-5, 1e-4, 1e-4), 0.05, 0.003)
    assert str(batch).startswith("Rattleback (a batch of 2, shape (2,))")
    assert "mass=(0.1, 0.2)" in repr(batch)
