"""Dissipative forces and torques: the paper's quadratic drag, viscous damping, a harvester load."""

from __future__ import annotations

import abc

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._checks import values_repr


def _f64(x):
    return jnp.asarray(x, dtype=jnp.float64)


class AbstractDissipation(eqx.Module):
    """A force on the centre of mass and a torque about it, both in body axes.

    `__call__(w, u, v)` takes the angular velocity `w` (rad/s), the upward vertical `u`
    and the centre-of-mass velocity `v` relative to the platform (m/s), all in body
    axes, and returns `(force, torque)` in N and N m. The power they draw from the body
    is `force @ v + torque @ w` (W, negative for dissipation).
    """

    __repr__ = values_repr

    @abc.abstractmethod
    def __call__(
        self, w: Float[Array, 3], u: Float[Array, 3], v: Float[Array, 3]
    ) -> tuple[Float[Array, 3], Float[Array, 3]]:
        """Return `(force, torque)` in body axes."""


class QuadraticDrag(AbstractDissipation):
    r"""The paper's aerodynamic drag (section 3), quadratic in body-axis velocity components.

    $f_{d,i} = -d_{v_i} |v_i| v_i$ and $\tau_{d,i} = -d_{\omega_i} |\omega_i|\omega_i$.

    **Fields:**

    - `dv`: $(d_{v_1}, d_{v_2}, d_{v_3})$ in N s^2/m^2 = kg/m.
    - `dw`: $(d_{\omega_1}, d_{\omega_2}, d_{\omega_3})$ in N m s^2 = kg m^2.

    The paper's table values taken literally in SI stop a 0.7 g body almost at once; see
    `docs/paper_errata.md` and `PAPER_DRAG_SI` / `PAPER_DRAG_CGS`.
    """

    dv: Float[Array, 3]
    dw: Float[Array, 3]

    def __init__(self, dv: ArrayLike, dw: ArrayLike):
        self.dv = _f64(dv) * jnp.ones(3)
        self.dw = _f64(dw) * jnp.ones(3)

    def __call__(self, w, u, v):
        return -self.dv * jnp.abs(v) * v, -self.dw * jnp.abs(w) * w


class ViscousTorque(AbstractDissipation):
    r"""Linear torque damping $\tau_i = -c_i\omega_i$ in body axes.

    **Fields:**

    - `c`: $(c_1, c_2, c_3)$ in N m s (a scalar is broadcast).
    """

    c: Float[Array, 3]

    def __init__(self, c: ArrayLike):
        self.c = _f64(c) * jnp.ones(3)

    def __call__(self, w, u, v):
        return jnp.zeros(3), -self.c * w


class SpinLoad(AbstractDissipation):
    r"""A load opposing spin about the vertical: $\tau = -c_e (\omega\cdot\hat u)\hat u$.

    This is the electromagnetic load of a harvester: it absorbs the power
    $c_e n^2$, with $n = -\omega\cdot\hat u$ the spin rate.

    **Fields:**

    - `c_e`: load coefficient in N m s.
    """

    c_e: Float[Array, ""]

    def __init__(self, c_e: ArrayLike):
        self.c_e = _f64(c_e)

    def __call__(self, w, u, v):
        return jnp.zeros(3), -self.c_e * jnp.dot(w, u) * u


class Dissipations(AbstractDissipation):
    """Sum of several dissipations, e.g. `Dissipations((QuadraticDrag(...), SpinLoad(...)))`."""

    terms: tuple[AbstractDissipation, ...]

    def __init__(self, terms):
        self.terms = tuple(terms)

    def __call__(self, w, u, v):
        f = jnp.zeros(3)
        tau = jnp.zeros(3)
        for term in self.terms:
            fi, ti = term(w, u, v)
            f = f + fi
            tau = tau + ti
        return f, tau


# The parameter table of the paper (Tab. simulationpara), as printed.
_PAPER_DV = (0.65e-1, 0.19e-1, 0.175e-1)
_PAPER_DW = (0.55e-3, 0.03e-3, 0.189e-3)


def paper_drag(units: str = "cgs") -> QuadraticDrag:
    """The paper's drag coefficients (Tab. simulationpara), read in the given unit system.

    **Arguments:**

    - `units`: `"si"` takes the printed numbers literally (kg/m and kg m^2), which stops
        the paper's 0.7 g body within milliseconds and cannot give the paper's Fig.
        spinresonance2; `"cgs"` reads them as g/cm and g cm^2 (factors 0.1 and 1e-7),
        which gives a resonance peak somewhat lower than the conservative one, as the
        paper describes; `"mixed"` keeps the linear coefficients in SI (kg/m, a
        plausible if large air drag) and reads the angular ones in g cm^2. See
        `docs/paper_errata.md` for the measurements.

    **Returns:**

    A `QuadraticDrag`.

    **Raises:**

    `ValueError` for any other `units`.
    """
    if units == "si":
        return QuadraticDrag(_PAPER_DV, _PAPER_DW)
    if units == "cgs":
        return QuadraticDrag(jnp.asarray(_PAPER_DV) * 0.1, jnp.asarray(_PAPER_DW) * 1e-7)
    if units == "mixed":
        return QuadraticDrag(_PAPER_DV, jnp.asarray(_PAPER_DW) * 1e-7)
    raise ValueError(f"units must be 'si', 'cgs' or 'mixed', got {units!r}")
