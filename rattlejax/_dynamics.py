r"""The nonlinear rolling model (paper section 2) and its observables.

State $y = (\omega_1, \omega_2, \omega_3, u_1, u_2, u_3)$: the angular velocity and the
upward unit vertical, both in body axes. Upright rest is $u = (0, 0, -1)$.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._body import Rattleback
from ._checks import values_repr
from ._constants import G
from ._contact_law import AbstractContact, RollingContact
from ._dissipation import AbstractDissipation
from ._excitation import AbstractExcitation, direct_stage


class Model(eqx.Module):
    """A rattleback on a platform: body, platform excitation, dissipation, gravity.

    **Fields:**

    - `body`: the `Rattleback`.
    - `base`: an `AbstractExcitation` (platform acceleration), or `None` for a fixed platform.
    - `drag`: an `AbstractDissipation` (e.g. `QuadraticDrag`, `SpinLoad`,
        `Dissipations((...))`), or `None` for the conservative model.
    - `g`: gravitational acceleration in m/s^2 (default `rattlejax.G` = 9.81).
    - `contact`: the contact law, `RollingContact()` (the paper's rolling without slip,
        the default) or `CoulombContact(mu, restitution)` (slip, flight and impacts;
        `simulate` then returns a `ContactSolution`).
    """

    __repr__ = values_repr

    body: Rattleback
    base: AbstractExcitation | None = None
    drag: AbstractDissipation | None = None
    g: Float[Array, ""] = eqx.field(default=G, converter=lambda x: jnp.asarray(x, jnp.float64))
    contact: AbstractContact = eqx.field(default_factory=RollingContact)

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


def _adjugate_sym3(S11, S12, S13, S22, S23, S33):
    """Upper triangle of the adjugate of a symmetric 3x3 matrix, and its determinant."""
    C11 = S22 * S33 - S23 * S23
    C12 = S13 * S23 - S12 * S33
    C13 = S12 * S23 - S13 * S22
    C22 = S11 * S33 - S13 * S13
    C23 = S12 * S13 - S11 * S23
    C33 = S11 * S22 - S12 * S12
    return (C11, C12, C13, C22, C23, C33), S11 * C11 + S12 * C12 + S13 * C13


def _adjugate_solve(C, det, b1, b2, b3):
    """The solution of S x = b from `_adjugate_sym3` of S, by components."""
    C11, C12, C13, C22, C23, C33 = C
    return (
        (C11 * b1 + C12 * b2 + C13 * b3) / det,
        (C12 * b1 + C22 * b2 + C23 * b3) / det,
        (C13 * b1 + C23 * b2 + C33 * b3) / det,
    )


def _solve_sym3(S, b):
    """Solve S x = b for a symmetric 3x3 S by its adjugate (no LU on the hot path)."""
    C, det = _adjugate_sym3(S[0, 0], S[0, 1], S[0, 2], S[1, 1], S[1, 2], S[2, 2])
    return jnp.stack(_adjugate_solve(C, det, b[0], b[1], b[2]))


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


class _Prepared(eqx.Module):
    """The constants of a `Model` that the component field reads, computed once per lane
    (outside any integration loop): mass, squared semi-axes, the six entries of the
    symmetric inertia tensor, the centre-of-mass offset, gravity, base and drag."""

    mass: Array
    a_sq: tuple
    inertia: tuple  # (I11, I12, I13, I22, I23, I33)
    com_offset: Array
    g: Array
    base: AbstractExcitation | None
    drag: AbstractDissipation | None


def prepare(model: Model) -> _Prepared:
    """Precompute what `field_components` needs from `model` (trigonometry of the body
    axes included), so that a fixed-step loop does not redo it at every stage."""
    body = model.body
    a = body.semi_axes
    I = body.inertia_matrix
    return _Prepared(
        mass=body.mass,
        a_sq=tuple(a[i] * a[i] for i in range(3)),
        inertia=(I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2]),
        com_offset=body.com_offset,
        g=model.g,
        base=model.base,
        drag=model.drag,
    )


class _Given(AbstractExcitation):
    """A platform acceleration already evaluated at the stage time (the fixed-step loop)."""

    value: Array

    def accel(self, t):
        return self.value

    def peak_accel(self):
        return jnp.abs(self.value)


def stage_table(p: _Prepared, dt, offsets):
    """Per-run table of the base's stage accelerations (`AbstractExcitation.stage_table`)."""
    return None if p.base is None else p.base.stage_table(dt, offsets)


def at_stages(p: _Prepared, t, dt, offsets, table, stage=direct_stage) -> tuple:
    """One `_Prepared` per stage time `t + c dt`, each with its platform acceleration
    evaluated (`AbstractExcitation.stage_accels`: a sinusoid costs one cosine and one
    sine per step instead of one cosine per stage)."""
    if p.base is None:
        return (p,) * len(offsets)
    accs = p.base.stage_accels(t, dt, offsets, table, stage)
    return tuple(eqx.tree_at(lambda q: q.base, p, _Given(jnp.asarray(a, jnp.float64))) for a in accs)


def field_components(t, yc: tuple, p: _Prepared, stage=direct_stage) -> tuple:
    r"""`vector_field` written on the six state components one scalar at a time.

    Same equations and the same closed-form 3x3 solve as `vector_field` (equal to it to
    round-off; see tests); `p` is `prepare(model)`. Under `vmap` every operation acts on a
    contiguous `(lanes,)` array, which XLA vectorises across lanes (the stacked form works
    on a minor axis of length 3 or 6). The fixed-step path of `integrate` uses it.

    The work is split in three parts, each computed by `stage(fn, *args)` (default: just
    `fn(*args)`): the kinematics, the right-hand side with the matrix, the solve. The
    integrator passes a fusion barrier, so that XLA computes the shared pieces once instead
    of once per output (see `rattlejax._integrate`).
    """
    kin = stage(_kinematics_c, t, yc, p)
    rhs = stage(_rhs_c, yc, kin, p)
    return stage(_solve_c, yc, kin, rhs)


def _kinematics_c(t, yc, p):
    w1, w2, w3, u1, u2, u3 = yc
    s1, s2, s3 = p.a_sq
    # r = -k (a^2 u) - (0, 0, h), k = (u . a^2 u)^(-1/2)    (paper eqs. rdef, kdef)
    Au1, Au2, Au3 = s1 * u1, s2 * u2, s3 * u3
    uAu = u1 * Au1 + u2 * Au2 + u3 * Au3
    k = jnp.sqrt(uAu) / uAu  # = uAu^(-1/2); vectorised (XLA:CPU emits its rsqrt as a scalar loop)
    r1, r2, r3 = -k * Au1, -k * Au2, -k * Au3 - p.com_offset
    # u' = u x w    (paper eq. udot)
    ud1 = u2 * w3 - u3 * w2
    ud2 = u3 * w1 - u1 * w3
    ud3 = u1 * w2 - u2 * w1
    kd = -(k * k * k) * (Au1 * ud1 + Au2 * ud2 + Au3 * ud3)
    rd1 = -(k * s1 * ud1 + kd * Au1)  # paper eq. rdotdef
    rd2 = -(k * s2 * ud2 + kd * Au2)
    rd3 = -(k * s3 * ud3 + kd * Au3)
    g_app = p.g if p.base is None else p.g + p.base.accel(t)
    return (r1, r2, r3), (ud1, ud2, ud3), (rd1, rd2, rd3), jnp.asarray(g_app, jnp.float64)


def _rhs_c(yc, kin, p):
    w1, w2, w3, u1, u2, u3 = yc
    (r1, r2, r3), _, (rd1, rd2, rd3), g_app = kin
    M = p.mass
    I11, I12, I13, I22, I23, I33 = p.inertia
    # q = r' x w + (w x r) x w + g_app u
    c1 = w2 * r3 - w3 * r2
    c2 = w3 * r1 - w1 * r3
    c3 = w1 * r2 - w2 * r1
    q1 = (rd2 * w3 - rd3 * w2) + (c2 * w3 - c3 * w2) + g_app * u1
    q2 = (rd3 * w1 - rd1 * w3) + (c3 * w1 - c1 * w3) + g_app * u2
    q3 = (rd1 * w2 - rd2 * w1) + (c1 * w2 - c2 * w1) + g_app * u3
    # b = M r x q + (I w) x w
    Iw1 = I11 * w1 + I12 * w2 + I13 * w3
    Iw2 = I12 * w1 + I22 * w2 + I23 * w3
    Iw3 = I13 * w1 + I23 * w2 + I33 * w3
    b1 = M * (r2 * q3 - r3 * q2) + (Iw2 * w3 - Iw3 * w2)
    b2 = M * (r3 * q1 - r1 * q3) + (Iw3 * w1 - Iw1 * w3)
    b3 = M * (r1 * q2 - r2 * q1) + (Iw1 * w2 - Iw2 * w1)
    if p.drag is not None:
        # v = r x w (no slip); the dissipation takes and returns 3-vectors
        v = jnp.stack([r2 * w3 - r3 * w2, r3 * w1 - r1 * w3, r1 * w2 - r2 * w1])
        f_d, tau_d = p.drag(jnp.stack([w1, w2, w3]), jnp.stack([u1, u2, u3]), v)
        b1 = b1 + tau_d[0] - (r2 * f_d[2] - r3 * f_d[1])
        b2 = b2 + tau_d[1] - (r3 * f_d[0] - r1 * f_d[2])
        b3 = b3 + tau_d[2] - (r1 * f_d[1] - r2 * f_d[0])
    # S = I + M (|r|^2 E - r r^T), solved by its adjugate C / det
    rr = r1 * r1 + r2 * r2 + r3 * r3
    S11 = I11 + M * (rr - r1 * r1)
    S12 = I12 - M * r1 * r2
    S13 = I13 - M * r1 * r3
    S22 = I22 + M * (rr - r2 * r2)
    S23 = I23 - M * r2 * r3
    S33 = I33 + M * (rr - r3 * r3)
    C, det = _adjugate_sym3(S11, S12, S13, S22, S23, S33)
    return (b1, b2, b3), C, det


def _solve_c(yc, kin, rhs):
    _, (ud1, ud2, ud3), _, _ = kin
    (b1, b2, b3), C, det = rhs
    return (*_adjugate_solve(C, det, b1, b2, b3), ud1, ud2, ud3)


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
