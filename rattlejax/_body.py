"""The rigid body: an ellipsoid with tilted inertia axes and an optional centre-of-mass offset."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._checks import as_real, check_finite, check_trailing_shape, is_traced, to_float64

_UNITS = {"mass": "kg", "semi_axes": "m", "principal_inertia": "kg m^2", "delta": "rad", "com_offset": "m"}


def _as_float(name: str, x) -> Array:
    return to_float64(name, x, _UNITS.get(name, ""))


def _batch_shape(fields: dict) -> tuple:
    """The common batch shape of the fields (scalars: their shape; (3,)-vectors: all but the last axis)."""
    for k, v in fields.items():
        if v.size == 0:
            raise ValueError(f"{k} must not be empty, got shape {tuple(v.shape)} ({_UNITS[k]})")
    shapes = {k: (v.shape[:-1] if k in ("semi_axes", "principal_inertia") else v.shape) for k, v in fields.items()}
    try:
        return tuple(np.broadcast_shapes(*shapes.values()))
    except ValueError:
        desc = ", ".join(f"{k} {tuple(v.shape)}" for k, v in fields.items())
        raise ValueError(
            f"the body's fields must describe one body (mass, delta, com_offset scalars; semi_axes, "
            f"principal_inertia of shape (3,)) or batches of the same shape, got shapes {desc}"
        ) from None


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
    carry a leading batch axis (use `jax.vmap` over it). Give the batched fields their
    batch axes; fields given once (e.g. a scalar `com_offset`) are broadcast to the batch.

    Construction checks types and shapes only (a `TypeError` for non-numbers, a
    `ValueError` for wrong or incompatible shapes or empty fields), so bodies can be
    built under `jit` and `vmap`; the physical checks (positive mass, axes and
    moments, the triangle inequalities, the centre of mass inside the body) run where
    a body is used, in `rattlejax.check_body`.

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
    semi_axes: Float[Array, 3]
    principal_inertia: Float[Array, 3]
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
        self.mass = _as_float("mass", mass)
        self.semi_axes = _as_float("semi_axes", semi_axes)
        self.principal_inertia = _as_float("principal_inertia", principal_inertia)
        self.delta = _as_float("delta", delta)
        self.com_offset = _as_float("com_offset", com_offset)
        check_trailing_shape("semi_axes", self.semi_axes, (3,), "(a1, a2, a3) in m")
        check_trailing_shape("principal_inertia", self.principal_inertia, (3,), "(I11, I22, I33) in kg m^2")
        fields = {k: getattr(self, k) for k in _UNITS}
        batch = _batch_shape(fields)
        if batch:  # a batch: every leaf carries the batch axes (shared values are broadcast), so it vmaps
            for k, v in fields.items():
                tail = (3,) if k in ("semi_axes", "principal_inertia") else ()
                if v.shape != batch + tail:
                    setattr(self, k, jnp.broadcast_to(v, batch + tail))

    def _values(self):
        """Each field as a numpy value, or None where a field is traced or not an array."""
        out = {}
        for k in _UNITS:
            v = getattr(self, k)
            if is_traced(v):
                return None
            try:
                out[k] = np.asarray(v, np.float64)
            except (TypeError, ValueError):
                return None
        return out

    def __repr__(self) -> str:
        """`Rattleback(mass=..., ...)` with the values (evaluable for a single body); under a
        transformation (traced fields) the shapes, as equinox prints them."""
        vals = self._values()
        if vals is None:
            return eqx.Module.__repr__(self)

        def fmt(v):
            if v.ndim == 0:
                return repr(float(v))
            if v.ndim == 1:
                return "(" + ", ".join(repr(float(x)) for x in v) + ")"
            return np.array2string(v, separator=", ", precision=6)

        return "Rattleback(" + ", ".join(f"{k}={fmt(v)}" for k, v in vals.items()) + ")"

    def __str__(self) -> str:
        """One line per field, with its unit (6 significant digits)."""
        vals = self._values()
        if vals is None:
            return eqx.Module.__repr__(self)
        batch = _batch_shape(vals)
        head = f"Rattleback (a batch of {int(np.prod(batch))}, shape {batch})" if batch else "Rattleback"
        rows = [
            f"  {k:<17} = {np.array2string(v, separator=', ', precision=6) if v.ndim else f'{float(v):.6g}'} {_UNITS[k]}"
            for k, v in vals.items()
        ]
        return "\n".join([head] + rows)

    @classmethod
    def solid_ellipsoid(
        cls,
        mass: ArrayLike,
        semi_axes: ArrayLike,
        delta: ArrayLike,
        com_offset: ArrayLike = 0.0,
    ) -> Rattleback:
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

        **Raises:**

        `TypeError` for non-numeric arguments, `ValueError` if `semi_axes` does not
        have shape (3,) (or (..., 3) for a batch). The physical checks (positive
        values, centre of mass inside the body) run where the body is used
        (`rattlejax.check_body`).
        """
        a = _as_float("semi_axes", semi_axes)
        m = _as_float("mass", mass)
        check_trailing_shape("semi_axes", a, (3,), "(a1, a2, a3) in m")
        xp = jnp if is_traced(a, m) else np  # concrete bodies (the presets) without small eager programs
        a, m = xp.asarray(a), xp.asarray(m)
        a2 = a**2
        moments = xp.stack(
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
    ) -> Rattleback:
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

        `TypeError` for a non-numeric `inertia`; `ValueError` if it is not a finite,
        symmetric (3, 3) matrix with $I_{13} = I_{23} = 0$.
        """
        J = as_real("inertia", inertia, "kg m^2")
        if J is None:
            raise TypeError("inertia must be a concrete (3, 3) array: from_inertia_tensor cannot run under jit/vmap")
        if J.shape != (3, 3):
            raise ValueError(f"inertia must have shape (3, 3) (kg m^2), got shape {J.shape}")
        check_finite("inertia", J, "kg m^2")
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
    def radii_of_curvature(self) -> Float[Array, 2]:
        """Radii of curvature of the surface at the upright contact point, $(a_1^2/a_3, a_2^2/a_3)$ (m).

        The upright rest state is stable when both exceed `com_height`.
        """
        a = self.semi_axes
        return jnp.stack([a[..., 0] ** 2 / a[..., 2], a[..., 1] ** 2 / a[..., 2]], -1)
