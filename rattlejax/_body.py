"""The rigid body: an ellipsoid with tilted inertia axes and an optional centre-of-mass offset."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float


def _as_float(x) -> Array:
    return jnp.asarray(x, dtype=jnp.float64)


class Rattleback(eqx.Module):
    r"""An ellipsoidal rattleback rolling on its surface (paper section 2).

    The body frame $(b_1, b_2, b_3)$ is centred at the centre of mass with its axes along
    the geometric axes of the ellipsoid; $b_3$ points *down* when the body rests upright.
    The principal axes of inertia are turned by `delta` about $b_3$ from the geometric
    axes, so the inertia matrix in body axes is (paper eq. matrix, with its two typos
    corrected: the (2,2) entry is $I_{11}\sin^2\delta + I_{22}\cos^2\delta$ and the
    (3,3) entry is $I_{33}$)

    $$I = \begin{pmatrix} I_{11}\cos^2\delta + I_{22}\sin^2\delta &
    \tfrac12 (I_{11}-I_{22})\sin 2\delta & 0 \\
    \tfrac12 (I_{11}-I_{22})\sin 2\delta & I_{11}\sin^2\delta + I_{22}\cos^2\delta & 0\\
    0 & 0 & I_{33}\end{pmatrix},$$

    i.e. the principal axis of $I_{11}$ is $(\cos\delta, \sin\delta, 0)$ in body axes.

    All leaves are float64 arrays, so a batch of bodies is a `Rattleback` whose leaves
    carry a leading batch axis (use `jax.vmap` over it).

    **Fields:**

    - `mass`: mass $M$ in kg, scalar.
    - `semi_axes`: $(a_1, a_2, a_3)$ in m, shape (3,).
    - `principal_inertia`: $(I_{11}, I_{22}, I_{33})$ in kg m^2, about the centre of
        mass, shape (3,).
    - `delta`: angle in rad between the inertia and the geometric axes about $b_3$.
    - `com_offset`: $h$ in m, offset of the centre of mass from the ellipsoid centre
        along $b_3$. Positive $h$ moves the centre of mass towards the contact side
        (lower when upright), so its height at upright rest is $a_3 - h$. $h = 0$ is
        the paper's model.
    """

    mass: Float[Array, ""]
    semi_axes: Float[Array, "3"]
    principal_inertia: Float[Array, "3"]
    delta: Float[Array, ""]
    com_offset: Float[Array, ""]

    def __init__(
        self,
        mass: ArrayLike,
        semi_axes: ArrayLike,
        principal_inertia: ArrayLike,
        delta: ArrayLike,
        com_offset: ArrayLike = 0.0,
    ):
        self.mass = _as_float(mass)
        self.semi_axes = _as_float(semi_axes)
        self.principal_inertia = _as_float(principal_inertia)
        self.delta = _as_float(delta)
        self.com_offset = _as_float(com_offset)

    @classmethod
    def solid_ellipsoid(
        cls,
        mass: ArrayLike,
        semi_axes: ArrayLike,
        delta: ArrayLike,
        com_offset: ArrayLike = 0.0,
    ) -> "Rattleback":
        r"""A homogeneous solid ellipsoid: $I_{11} = M(a_2^2 + a_3^2)/5$, and cyclically.

        A homogeneous ellipsoid has its inertia axes along its geometric axes; a
        non-zero `delta` (and `com_offset`) stands for ballast whose own contribution to
        the principal moments is neglected, as in the paper, which tilts the axes of an
        otherwise homogeneous body.

        **Arguments:**

        - `mass`: kg.
        - `semi_axes`: $(a_1, a_2, a_3)$ in m.
        - `delta`: rad.
        - `com_offset`: m (see `Rattleback`).

        **Returns:**

        A `Rattleback`.
        """
        a = _as_float(semi_axes)
        m = _as_float(mass)
        a2 = a**2
        moments = jnp.stack(
            [a2[..., 1] + a2[..., 2], a2[..., 0] + a2[..., 2], a2[..., 0] + a2[..., 1]],
            axis=-1,
        )
        return cls(m, a, m[..., None] * moments / 5.0, delta, com_offset)

    @classmethod
    def from_inertia_tensor(
        cls,
        mass: ArrayLike,
        semi_axes: ArrayLike,
        inertia: ArrayLike,
        com_offset: ArrayLike = 0.0,
    ) -> "Rattleback":
        r"""A body from its full inertia tensor about the centre of mass, in body axes.

        This is the form Kane & Levinson (1982) and Garcia & Hubbard (1988) give:
        diagonal entries $A, B, C$ and one product of inertia $D$ in the $b_1 b_2$ plane.
        The tensor is diagonalised in that plane; the principal moment whose axis is
        nearer $b_1$ is called $I_{11}$ and $|\delta| \le \pi/4$.

        **Arguments:**

        - `mass`: kg.
        - `semi_axes`: m.
        - `inertia`: symmetric (3, 3) tensor in kg m^2. Its $b_3$ row and column must be
            $(0, 0, C)$: a $b_3$ axis that is not principal cannot be represented by the
            paper's parametrisation.
        - `com_offset`: m.

        **Returns:**

        A `Rattleback` whose `inertia_matrix` equals `inertia`.

        **Raises:**

        `ValueError` if `inertia` is not a symmetric (3, 3) matrix with $I_{13} = I_{23} = 0$.
        """
        import numpy as np

        J = np.asarray(inertia, dtype=np.float64)
        if J.shape != (3, 3):
            raise ValueError(f"inertia must have shape (3, 3), got {J.shape}")
        scale = np.max(np.abs(J))
        if not np.allclose(J, J.T, rtol=0, atol=1e-12 * scale):
            raise ValueError("inertia must be symmetric")
        if abs(J[0, 2]) > 1e-12 * scale or abs(J[1, 2]) > 1e-12 * scale:
            raise ValueError(
                "inertia[0, 2] and inertia[1, 2] must be 0 (b3 must be a principal axis); "
                f"got {J[0, 2]!r} and {J[1, 2]!r}"
            )
        d = J[0, 0] - J[1, 1]
        if d != 0.0:
            delta = 0.5 * np.arctan(2.0 * J[0, 1] / d)
        else:
            delta = np.sign(J[0, 1]) * np.pi / 4
        diff = d * np.cos(2 * delta) + 2 * J[0, 1] * np.sin(2 * delta)
        mean = 0.5 * (J[0, 0] + J[1, 1])
        principal = np.array([mean + 0.5 * diff, mean - 0.5 * diff, J[2, 2]])
        return cls(mass, semi_axes, principal, delta, com_offset)

    @property
    def inertia_matrix(self) -> Float[Array, "3 3"]:
        """Inertia tensor about the centre of mass in body axes (kg m^2), corrected eq. matrix."""
        i11, i22, i33 = (self.principal_inertia[..., i] for i in range(3))
        c, s = jnp.cos(self.delta), jnp.sin(self.delta)
        i1 = i11 * c**2 + i22 * s**2
        i2 = i11 * s**2 + i22 * c**2
        i12 = 0.5 * (i11 - i22) * jnp.sin(2 * self.delta)
        z = jnp.zeros_like(i1)
        return jnp.stack(
            [
                jnp.stack([i1, i12, z], -1),
                jnp.stack([i12, i2, z], -1),
                jnp.stack([z, z, i33], -1),
            ],
            -2,
        )

    @property
    def com_height(self) -> Float[Array, ""]:
        """Height of the centre of mass above the contact point at upright rest, $a_3 - h$ (m)."""
        return self.semi_axes[..., 2] - self.com_offset

    @property
    def radii_of_curvature(self) -> Float[Array, "2"]:
        """Radii of curvature of the surface at the upright contact point, $(a_1^2/a_3, a_2^2/a_3)$ (m).

        The upright rest state is stable when both exceed `com_height`.
        """
        a = self.semi_axes
        return jnp.stack([a[..., 0] ** 2 / a[..., 2], a[..., 1] ** 2 / a[..., 2]], -1)
