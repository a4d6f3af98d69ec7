r"""The nonlinear rolling model (paper section 2) and its observables.

State $y = (\omega_1, \omega_2, \omega_3, u_1, u_2, u_3)$: the angular velocity and the
upward unit vertical, both in body axes. Upright rest is $u = (0, 0, -1)$.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._body import Rattleback
from ._constants import G
from ._dissipation import AbstractDissipation
from ._excitation import AbstractExcitation


class Model(eqx.Module):
    """A rattleback on a platform: body, platform excitation, dissipation, gravity.

    **Fields:**

    - `body`: the `Rattleback`.
    - `base`: an `AbstractExcitation` (platform acceleration), or `None` for a fixed platform.
    - `drag`: an `AbstractDissipation` (e.g. `QuadraticDrag`, `SpinLoad`,
        `Dissipations((...))`), or `None` for the conservative model.
    - `g`: gravitational acceleration in m/s^2 (default `rattlejax.G` = 9.81).
    """

    body: Rattleback
    base: AbstractExcitation | None = None
    drag: AbstractDissipation | None = None
    g: Float[Array, ""] = eqx.field(default=G, converter=lambda x: jnp.asarray(x, jnp.float64))

    def g_app(self, t: Float[ArrayLike, ""]) -> Float[Array, ""]:
        """Apparent gravity $g + a(t)$ in the platform frame (m/s^2)."""
        if self.base is None:
            return self.g
        return self.g + self.base.accel(t)


def _cross(a, b):
    return jnp.stack(
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    )


def _solve_sym3(S, b):
    """Solve S x = b for a symmetric 3x3 S by its adjugate (no LU on the hot path)."""
    a, bb, c = S[0, 0], S[0, 1], S[0, 2]
    d, e, f = S[1, 1], S[1, 2], S[2, 2]
    A11 = d * f - e * e
    A12 = c * e - bb * f
    A13 = bb * e - c * d
    A22 = a * f - c * c
    A23 = bb * c - a * e
    A33 = a * d - bb * bb
    det = a * A11 + bb * A12 + c * A13
    x0 = A11 * b[0] + A12 * b[1] + A13 * b[2]
    x1 = A12 * b[0] + A22 * b[1] + A23 * b[2]
    x2 = A13 * b[0] + A23 * b[1] + A33 * b[2]
    return jnp.stack([x0, x1, x2]) / det


def contact_vector(u: Float[Array, 3], body: Rattleback) -> Float[Array, 3]:
    r"""Vector $r$ from the centre of mass to the contact point, body axes (m).

    $r = p(u) - (0, 0, h)$ with $p(u) = -k(u_1a_1^2, u_2a_2^2, u_3a_3^2)$ and
    $k = (u_1^2a_1^2 + u_2^2a_2^2 + u_3^2a_3^2)^{-1/2}$ (paper eqs. rdef, kdef).
    """
    a2 = body.semi_axes**2
    Au = a2 * u
    k = 1.0 / jnp.sqrt(jnp.dot(u, Au))
    return -k * Au - jnp.array([0.0, 0.0, 1.0]) * body.com_offset


def _kinematics(y, body):
    """Shared pieces: w, u, r, r', u' and the centre-of-mass velocity."""
    w, u = y[:3], y[3:]
    a2 = body.semi_axes**2
    Au = a2 * u
    k = 1.0 / jnp.sqrt(jnp.dot(u, Au))
    r = -k * Au - jnp.array([0.0, 0.0, 1.0]) * body.com_offset
    udot = _cross(u, w)  # paper eq. udot
    kdot = -(k**3) * jnp.dot(Au, udot)
    rdot = -(k * a2 * udot + kdot * Au)  # paper eq. rdotdef
    v = _cross(r, w)  # no slip: v + w x r = 0
    return w, u, r, rdot, udot, v


def _accelerations(t, y, model):
    """Return (w', u', r, r', v, f_d) for one state."""
    body = model.body
    w, u, r, rdot, udot, v = _kinematics(y, body)
    I = body.inertia_matrix
    M = body.mass
    rhs = M * _cross(r, _cross(rdot, w) + _cross(_cross(w, r), w) + model.g_app(t) * u)
    rhs = rhs + _cross(I @ w, w)
    f_d = jnp.zeros(3)
    if model.drag is not None:
        f_d, tau_d = model.drag(w, u, v)
        rhs = rhs + tau_d - _cross(r, f_d)
    # I'(u) = I + M [r x][r x]^T = I + M (|r|^2 E - r r^T), symmetric positive definite.
    Ip = I + M * (jnp.dot(r, r) * jnp.eye(3) - jnp.outer(r, r))
    wdot = _solve_sym3(Ip, rhs)
    return wdot, udot, r, rdot, v, f_d


def vector_field(t: Float[ArrayLike, ""], y: Float[Array, 6], model: Model) -> Float[Array, 6]:
    r"""Time derivative of the state, for one state and one model (paper eq. omgdot).

    $$I\dot\omega + M r\times(\dot\omega\times r) = M r\times\big(\dot r\times\omega
    + (\omega\times r)\times\omega + g_{app}\hat u\big) + I\omega\times\omega
    + \tau_d - r\times f_d,\qquad \dot{\hat u} = \hat u\times\omega,$$

    where $f_d$ (at the centre of mass) and $\tau_d$ come from `model.drag`. The 3x3
    system is solved in closed form. Pure and traceable: use with `jax.jit`,
    `jax.vmap`, `jax.jacfwd` and `jax.grad`; it has the signature diffrax expects
    (`args = model`).

    **Arguments:**

    - `t`: time in s (enters only through the platform excitation).
    - `y`: state, shape (6,).
    - `model`: a `Model`.

    **Returns:**

    $dy/dt$, shape (6,).
    """
    wdot, udot, *_ = _accelerations(t, y, model)
    return jnp.concatenate([wdot, udot])


def spin_rate(y: Float[Array, 6]) -> Float[Array, ""]:
    r"""Spin rate about the vertical $n = -\omega\cdot\hat u$ (rad/s, paper section 3).

    Positive for the preferred (stable) spin direction of the presets.
    """
    return -jnp.dot(y[:3], y[3:])


def com_height(y: Float[Array, 6], body: Rattleback) -> Float[Array, ""]:
    """Height of the centre of mass above the platform, $-r\\cdot\\hat u$ (m)."""
    return -jnp.dot(contact_vector(y[3:], body), y[3:])


def energy(y: Float[Array, 6], model: Model) -> Float[Array, ""]:
    r"""Total mechanical energy in the platform frame (J).

    $E = \tfrac12 M|v|^2 + \tfrac12\omega\cdot I\omega + M g z$, with $v = r\times\omega$
    and $z = -r\cdot\hat u$ the centre-of-mass height; $g$ is the true gravity (the
    platform's acceleration does work on the body and changes $E$).
    """
    body = model.body
    w, u, r, _, _, v = _kinematics(y, body)
    I = body.inertia_matrix
    return 0.5 * body.mass * jnp.dot(v, v) + 0.5 * jnp.dot(w, I @ w) - body.mass * model.g * jnp.dot(r, u)


class ContactForce(eqx.Module):
    """Contact force of the platform on the body and what it demands of the contact.

    **Fields:**

    - `force`: the force in body axes (N).
    - `normal`: its component along the upward vertical (N); `<= 0` means lift-off.
    - `tangential`: magnitude of its horizontal part (N).
    - `friction_demand`: `tangential / normal`, the friction coefficient the no-slip
        contact needs (`inf` when `normal <= 0`).
    - `lift_off`: boolean, `normal <= 0`: the rolling model is not valid there.
    """

    force: Float[Array, 3]
    normal: Float[Array, ""]
    tangential: Float[Array, ""]
    friction_demand: Float[Array, ""]
    lift_off: Array


def _contact_force_vector(t, y, model, accelerations):
    """Contact force (N, body axes) from the output of `_accelerations` at the same state."""
    wdot, _, r, rdot, v, f_d = accelerations
    w, u = y[:3], y[3:]
    M = model.body.mass
    # v = -w x r; inertial derivative dv/dt = v' + w x v.
    dvdt = -_cross(wdot, r) - _cross(w, rdot) + _cross(w, v)
    return M * dvdt + M * model.g_app(t) * u - f_d


def contact_force(
    t: Float[ArrayLike, ""], y: Float[Array, 6], model: Model, ydot: Float[Array, 6] | None = None
) -> ContactForce:
    r"""Contact force from Newton's law, $f = M\,dv/dt + M g_{app}\hat u - f_d$ (paper eq. newton).

    **Arguments:**

    - `t`: time in s.
    - `y`: state, shape (6,).
    - `model`: a `Model`.
    - `ydot`: `vector_field(t, y, model)` when the caller has it already (an
        integrator's first stage); saves solving for the accelerations again.

    **Returns:**

    A `ContactForce`.
    """
    if ydot is None:
        acc = _accelerations(t, y, model)
    else:
        w, u, r, rdot, udot, v = _kinematics(y, model.body)
        f_d = jnp.zeros(3) if model.drag is None else model.drag(w, u, v)[0]
        acc = (ydot[:3], udot, r, rdot, v, f_d)
    f = _contact_force_vector(t, y, model, acc)
    u = y[3:]
    fn = jnp.dot(f, u)
    ft = jnp.linalg.norm(f - fn * u)
    lift = fn <= 0
    mu = jnp.where(lift, jnp.inf, ft / jnp.where(lift, 1.0, fn))
    return ContactForce(f, fn, ft, mu, lift)


def dissipated_power(y: Float[Array, 6], model: Model) -> Float[Array, ""]:
    """Power the dissipation does on the body, `f_d @ v + tau_d @ w` (W, <= 0 for a passive load)."""
    if model.drag is None:
        return jnp.zeros(())
    w, u, r, _, _, v = _kinematics(y, model.body)
    f_d, tau_d = model.drag(w, u, v)
    return jnp.dot(f_d, v) + jnp.dot(tau_d, w)


def injected_power(t: Float[ArrayLike, ""], y: Float[Array, 6], model: Model) -> Float[Array, ""]:
    r"""Power the moving platform injects into the body, $-M a(t)\,\dot z$ (W).

    With this and `dissipated_power`, $dE/dt$ = injected + dissipated, where $E$ is `energy`.
    """
    if model.base is None:
        return jnp.zeros(())
    w, u, r, _, _, v = _kinematics(y, model.body)
    zdot = jnp.dot(v, u)
    return -model.body.mass * model.base.accel(t) * zdot
