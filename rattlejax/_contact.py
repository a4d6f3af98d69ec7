r"""Beyond rolling: the rattleback that slips, flies and lands (`CoulombContact`).

One state for every phase, in the platform's frame (which translates vertically with the
platform, so gravity there is the apparent $g + a(t)$, as in the rolling model):

| slice | symbol | meaning |
| --- | --- | --- |
| 0:3 | $\omega$ | angular velocity, body axes (rad/s) |
| 3:6 | $\hat u$ | upward vertical, body axes |
| 6:9 | $\hat e_x$ | the platform's horizontal x axis, body axes (the heading) |
| 9:12 | $x$ | centre-of-mass position, platform axes (m; $x_3$ is its height) |
| 12:15 | $v$ | centre-of-mass velocity relative to the platform, platform axes (m/s) |
| 15 | $W_f$ | work of the contact friction so far (J) |
| 16 | $W_d$ | work of the dissipation (drag, load) so far (J) |
| 17 | $W_p$ | work of the platform's motion so far (J) |
| 18 | $W_i$ | energy change in impacts so far (J) |

The modes: 0 rolling (the contact point at rest on the platform), 1 slipping (touching,
the contact point sliding; Coulomb friction $-\mu N\hat s$), 2 flight (no contact force).
The contact force $F$ follows from the Delassus operator $W$ of the contact point
($\dot v_c = W F + b$): rolling solves $W F = -b$; slipping solves the normal component
with $F = N(\hat u - \mu\hat s)$; flight has $F = 0$. Mode changes are events located to
round-off on the Runge-Kutta step (regula falsi on the step length), with the event time
differentiated by the implicit function theorem. Equations: docs/model.md, "Beyond rolling".

The integrator is an adaptive Dopri8 (diffrax's `Dopri8.step` and its error estimate,
with the PI step-size controller of Hairer's DOP853, Lund-stabilised, beta 0.04) in one
`lax.while_loop`: forward-mode derivatives (`jax.jvp`, `jax.jacfwd`) go through it,
reverse mode does not.
"""

from __future__ import annotations

import typing

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._dynamics import _cross, _kinematics, contact_vector
from ._lazy import LazyModule

if typing.TYPE_CHECKING:
    import diffrax
else:
    diffrax = LazyModule("diffrax")

ROLLING, SLIPPING, FLIGHT = 0, 1, 2
#: Internal to the integrator: slipping at a speed below `STICK_SPEED` while rolling cannot
#: hold, with the slip along the onset direction (reported as slipping).
_ONSET = 3
#: Mode code -> name (the `mode` of a `ContactSolution`).
MODES = {ROLLING: "rolling", SLIPPING: "slipping", FLIGHT: "flight"}
N_STATE = 19
_W, _U, _EX, _X, _V = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 15)
_WF, _WD, _WP, _WI = 15, 16, 17, 18

#: A rebound slower than this (m/s, normal velocity of the contact point after an impact)
#: ends the bouncing: the body stays in contact (this stops an infinite sequence of ever
#: smaller bounces, the Zeno accumulation of a restitution coefficient e > 0, at a time
#: error below about 2 * 1e-7 / g per bounce).
REBOUND_MIN = 1e-7
#: Slip speeds below this (m/s) count as zero: the slip direction is then the onset
#: direction, the one along which the slip accelerates.
SLIP_ZERO = 1e-13
#: Slip speeds below this (m/s) are the ends of a slip, where the exact equation of the slip
#: direction is stiff: the direction of the slip velocity relaxes at a rate of order
#: $\mu N |W| / |v_t|$, which diverges at zero slip, so no explicit step could follow a slip
#: that starts from rest (every rolling-to-slipping transition) or one that comes to rest.
#: Below this speed a slip that friction cannot stop runs along the onset direction
#: (`_onset_direction`, the direction along which the slip accelerates parallel to itself,
#: where the exact direction relaxes to, within $O(\Omega |v_t| / (\mu N |W|))$ for a drift
#: of that direction at a rate $\Omega$), and one that friction can stop sticks: the
#: contact point is put at rest by a friction impulse of at most $M$ `STICK_SPEED`, booked as
#: friction work, which moves the stick time by about `STICK_SPEED` / ($\mu g$), 1e-9 s.
#: Also: a touching body slower than this may stick (after an impact whose impulse stopped
#: the slip).
STICK_SPEED = 1e-8


def _skew(a):
    z = jnp.zeros_like(a[0])
    return jnp.stack([jnp.stack([z, -a[2], a[1]]), jnp.stack([a[2], z, -a[0]]), jnp.stack([-a[1], a[0], z])])


def to_platform(b, u, ex):
    """Platform-axis components of a vector given in body axes."""
    ey = _cross(u, ex)
    return jnp.stack([jnp.dot(b, ex), jnp.dot(b, ey), jnp.dot(b, u)])


def to_body(p, u, ex):
    """Body-axis components of a vector given in platform axes."""
    ey = _cross(u, ex)
    return p[0] * ex + p[1] * ey + p[2] * u


class _Local(eqx.Module):
    """Everything at one state that the forces and events need (body axes)."""

    w: Array
    u: Array
    ex: Array
    r: Array  # centre of mass -> contact point
    rdot: Array  # its rate as the contact point moves over the surface
    vb: Array  # centre-of-mass velocity
    vc: Array  # velocity of the body's material point at the contact
    vt: Array  # its tangential (horizontal) part: the slip velocity
    W: Array  # Delassus matrix: acceleration of the contact point per unit force
    b: Array  # the contact point's acceleration without contact force
    Iinv: Array
    Iw: Array
    f_d: Array
    tau_d: Array
    g_app: Array
    gap: Array  # height of the lowest point of the body above the platform


def _local(t, y, model) -> _Local:
    body = model.body
    M = body.mass
    I = body.inertia_matrix
    w, u, ex = y[_W], y[_U], y[_EX]
    _, _, r, rdot, _, _ = _kinematics(y[:6], body)  # the rolling model's contact geometry
    vb = to_body(y[_V], u, ex)
    vc = vb + _cross(w, r)
    vt = vc - jnp.dot(vc, u) * u
    if model.drag is None:
        f_d, tau_d = jnp.zeros(3), jnp.zeros(3)
    else:
        f_d, tau_d = model.drag(w, u, vb)
    Iinv = jnp.linalg.inv(I)
    rx = _skew(r)
    Wm = jnp.eye(3) / M - rx @ Iinv @ rx
    g_app = jnp.asarray(model.g_app(t), jnp.float64)
    Iw = I @ w
    wdot_free = Iinv @ (tau_d + _cross(Iw, w))
    b = f_d / M - g_app * u + _cross(wdot_free, r) + _cross(w, _cross(w, r) + rdot)
    gap = y[_X][2] + jnp.dot(r, u)
    return _Local(w, u, ex, r, rdot, vb, vc, vt, Wm, b, Iinv, Iw, f_d, tau_d, g_app, gap)


def _unit(x, fallback):
    n = jnp.sqrt(jnp.dot(x, x))
    ok = n > 0
    return jnp.where(ok, x / jnp.where(ok, n, 1.0), fallback)


def _rolling_force(loc: _Local):
    """Contact force that keeps the contact point at rest (N, body axes)."""
    return jnp.linalg.solve(loc.W, -loc.b)


def _normal_tangential(F, u):
    N = jnp.dot(F, u)
    Ft = F - N * u
    return N, jnp.sqrt(jnp.dot(Ft, Ft)), Ft


def _friction_margin(loc: _Local, mu):
    r"""The rolling force's normal component $N_r$ and friction margin $\mu N_r - |F_{r,t}|$:
    friction holds the contact point where the margin is >= 0 (the one test of rolling's
    event, the slip onset's event, `decide` and the integrator's slow-slip step)."""
    N_r, Ft_r, _ = _normal_tangential(_rolling_force(loc), loc.u)
    return N_r, mu * N_r - Ft_r


def _slip_force(loc: _Local, s, mu):
    """Contact force while slipping along the unit horizontal `s`: $F = N(\\hat u - \\mu\\hat s)$
    with $N$ such that the contact point keeps its height."""
    d = loc.u - mu * s
    N = -jnp.dot(loc.u, loc.b) / jnp.dot(loc.u, loc.W @ d)
    return N * d, N


def _onset_direction(loc: _Local, mu):
    r"""Slip direction at zero slip speed: the unit horizontal $\hat s$ along which the slip
    then accelerates while friction $-\mu N\hat s$ opposes it.

    With the rolling force $F_r$ ($W F_r = -b$), the contact point's tangential acceleration
    in slip is $P W (N\hat u - \mu N\hat s - F_r)$; asking it to be $\lambda\hat s$ with
    $\lambda \ge 0$ gives $\hat s = (\lambda + \mu N T)^{-1} c$, with $T$ the tangential
    block of $W$ and $c = P W (N\hat u - F_r)$, and $\lambda$ the root of $|\hat s| = 1$
    (unique; bisection). $N$ and $\hat s$ are iterated to agreement. At the instant
    friction saturates ($|F_{r,t}| = \mu N$) this is $-F_{r,t}/|F_{r,t}|$, so the direction
    is continuous where rolling turns into slipping."""
    u, Wm = loc.u, loc.W
    F_r = _rolling_force(loc)
    N_r, _, Ft = _normal_tangential(F_r, u)
    e1 = _unit(loc.ex - jnp.dot(loc.ex, u) * u, jnp.array([1.0, 0.0, 0.0]))
    e2 = _cross(u, e1)
    T11, T12, T22 = e1 @ Wm @ e1, e1 @ Wm @ e2, e2 @ Wm @ e2
    s0 = _unit(-Ft, e1)

    def solve(N):
        c3 = Wm @ (N * u - F_r)
        c1, c2 = jnp.dot(c3, e1), jnp.dot(c3, e2)
        mN = mu * jnp.maximum(N, 0.0)

        def s_of(lam):
            A11, A12, A22 = lam + mN * T11, mN * T12, lam + mN * T22
            det = A11 * A22 - A12 * A12
            det = jnp.where(det == 0, 1e-300, det)
            return (A22 * c1 - A12 * c2) / det, (A11 * c2 - A12 * c1) / det

        def too_long(lam):
            x1, x2 = s_of(lam)
            return x1 * x1 + x2 * x2 > 1.0

        hi0 = jnp.sqrt(c1 * c1 + c2 * c2) + 1e-300

        def bis(_, lh):
            lo, hi = lh
            m = 0.5 * (lo + hi)
            t = too_long(m)
            return jnp.where(t, m, lo), jnp.where(t, hi, m)

        lo, hi = jax.lax.fori_loop(0, 64, bis, (jnp.zeros(()), hi0))
        x1, x2 = s_of(hi)
        return _unit(x1 * e1 + x2 * e2, s0)

    def outer(_, s):
        _, N = _slip_force(loc, s, mu)
        return solve(N)

    s = jax.lax.fori_loop(0, 3, outer, solve(N_r))
    return s


def _slip_direction(loc: _Local, mu):
    sp = jnp.sqrt(jnp.dot(loc.vt, loc.vt))
    moving = sp > SLIP_ZERO
    along = loc.vt / jnp.where(moving, sp, 1.0)
    return jnp.where(moving, along, _onset_direction(loc, mu))


def contact_force(loc: _Local, mode, mu):
    """Contact force (N, body axes) in `mode`."""
    return jax.lax.switch(
        jnp.clip(mode, 0, 3),
        [
            lambda: _rolling_force(loc),
            lambda: _slip_force(loc, _slip_direction(loc, mu), mu)[0],
            lambda: jnp.zeros(3),
            lambda: _slip_force(loc, _onset_direction(loc, mu), mu)[0],
        ],
    )


def field(t, y, args):
    """Time derivative of the hybrid state in the mode `args[1]` (`args = (model, mode)`)."""
    model, mode = args
    mu = model.contact.mu
    loc = _local(t, y, model)
    F = contact_force(loc, mode, mu)
    M = model.body.mass
    wdot = loc.Iinv @ (_cross(loc.r, F) + loc.tau_d + _cross(loc.Iw, loc.w))
    acc = (F + loc.f_d) / M - loc.g_app * loc.u
    vp = y[_V]
    base_acc = jnp.zeros(()) if model.base is None else model.base.accel(t)
    return jnp.concatenate(
        [
            wdot,
            _cross(loc.u, loc.w),
            _cross(loc.ex, loc.w),
            vp,
            to_platform(acc, loc.u, loc.ex),
            jnp.stack(
                [
                    jnp.dot(F, loc.vc),  # friction power (the normal part does no work: v_c . u = 0)
                    jnp.dot(loc.f_d, loc.vb) + jnp.dot(loc.tau_d, loc.w),
                    -M * base_acc * vp[2],
                    jnp.zeros(()),
                ]
            ),
        ]
    )


def events(t, y, model, mode, s_ref):
    """The two event functions of `mode`; a mode ends where one goes from > 0 to <= 0.

    rolling: the normal force, and $\\mu N - |F_t|$ (friction no longer suffices);
    slipping: the normal force, and the slip velocity along its direction at the step's
    start (the slip stops); flight: the gap under the body (touchdown), and a constant;
    the slip's onset (`_ONSET`): the normal force, and $|F_t| - \\mu N$ of the rolling force
    (friction can hold the contact again).
    """
    mu = model.contact.mu
    loc = _local(t, y, model)

    def rolling():
        return jnp.stack(_friction_margin(loc, mu))

    def slipping():
        _, N_s = _slip_force(loc, _slip_direction(loc, mu), mu)
        return jnp.stack([N_s, jnp.dot(loc.vt, s_ref) - STICK_SPEED])

    def flight():
        # touchdown: the gap closes while the contact point approaches (a zero of the gap
        # while it separates, just after a bounce, is not one)
        approaching = jnp.dot(loc.vc, loc.u) < 0
        return jnp.stack([jnp.where(approaching, loc.gap, jnp.abs(loc.gap) + 1e-300), jnp.ones(())])

    def onset():
        # the slip, along the onset direction, ends when friction can hold the contact again
        _, N_s = _slip_force(loc, _onset_direction(loc, mu), mu)
        return jnp.stack([N_s, -_friction_margin(loc, mu)[1]])

    return jax.lax.switch(jnp.clip(mode, 0, 3), [rolling, slipping, flight, onset])


def energy(y, model):
    r"""Mechanical energy in the platform frame, $\tfrac12 M|v|^2 + \tfrac12\omega\cdot I\omega + M g x_3$ (J)."""
    body = model.body
    w, v = y[_W], y[_V]
    return 0.5 * body.mass * jnp.dot(v, v) + 0.5 * jnp.dot(w, body.inertia_matrix @ w) + body.mass * model.g * y[_X][2]


def _project_contact(t, y, model, stick):
    """Put the body on the platform: gap zero, normal contact velocity zero (and with
    `stick`, no slip either: the velocity of rolling)."""
    loc = _local(t, y, model)
    vn = jnp.dot(loc.vc, loc.u)
    vb = jnp.where(stick, _cross(loc.r, loc.w), loc.vb - vn * loc.u)
    x = y[_X].at[2].set(-jnp.dot(loc.r, loc.u))
    return y.at[_X].set(x).at[_V].set(to_platform(vb, loc.u, loc.ex))


def decide(t, y, model, stick):
    """The mode of a touching body (gap zero, no normal velocity): rolling if friction can
    hold the contact point (with `stick`, i.e. no slip), else slipping if the normal force
    of slipping is positive, else flight."""
    mu = model.contact.mu
    loc = _local(t, y, model)
    N_r, margin = _friction_margin(loc, mu)
    s = jnp.where(stick, _onset_direction(loc, mu), _slip_direction(loc, mu))
    _, N_s = _slip_force(loc, s, mu)
    roll = stick & (N_r > 0) & (margin >= 0)  # friction holds up to its limit
    return jnp.where(roll, ROLLING, jnp.where(N_s > 0, SLIPPING, FLIGHT)).astype(jnp.int32)


def impact(t, y, model):
    r"""Velocities after a touchdown: Newton's restitution with Coulomb friction in
    Brach's algebraic form (R. M. Brach, *Rigid body collisions*, J. Appl. Mech. 56 (1989)
    133-138). The sticking impulse $P = W^{-1}(-e v_n\hat u - v_c)$ is taken when
    $|P_t| \le \mu P_n$; otherwise $P = P_n(\hat u - \mu\hat s)$ along the incoming slip
    $\hat s$, with $P_n$ from $v_n^+ = -e v_n$. Returns the new state and the rebound
    speed $v_n^+$ (m/s)."""
    mu, e = model.contact.mu, model.contact.restitution
    loc = _local(t, y, model)
    u = loc.u
    vn = jnp.minimum(jnp.dot(loc.vc, u), 0.0)  # no impulse on a contact point already separating
    P_stick = jnp.linalg.solve(loc.W, -e * vn * u - loc.vc)
    Pn, Pt, _ = _normal_tangential(P_stick, u)
    s = _unit(loc.vt, _onset_direction(loc, mu))
    d = u - mu * s
    Pn_slide = -(1.0 + e) * vn / jnp.dot(u, loc.W @ d)
    P = jnp.where(Pt <= mu * Pn, P_stick, Pn_slide * d)
    M = model.body.mass
    vb = loc.vb + P / M
    w = loc.w + loc.Iinv @ _cross(loc.r, P)
    y2 = y.at[_W].set(w).at[_V].set(to_platform(vb, u, loc.ex))
    y2 = y2.at[_WI].add(energy(y2, model) - energy(y, model))
    return y2, -e * vn


def contact_state(
    y: Float[ArrayLike, 6],
    body,
    *,
    com_velocity: Float[ArrayLike, 3] | None = None,
    height: float = 0.0,
    heading: float = 0.0,
) -> Float[Array, 19]:
    r"""The full state of `CoulombContact` from a rolling state $(\omega, \hat u)$.

    The centre of mass is above the platform's origin, the body's lowest point `height`
    above the platform (0: touching), its horizontal x axis turned by `heading` about
    the vertical. The centre-of-mass velocity is that of rolling ($v = r\times\omega$)
    unless `com_velocity` is given. `simulate` accepts this state, or the rolling state
    itself (which it completes with the defaults here).

    **Arguments:**

    - `y`: $(\omega_1, \omega_2, \omega_3, u_1, u_2, u_3)$, shape (6,).
    - `body`: the `Rattleback`.
    - `com_velocity`: centre-of-mass velocity relative to the platform (m/s), platform
        axes (x, y horizontal, z up).
    - `height`: gap under the body (m, >= 0).
    - `heading`: angle (rad) about the vertical from the horizontal projection of the
        body's $b_1$ axis to the platform's x axis.

    **Returns:**

    The state, shape (19,): $\omega$, $\hat u$, $\hat e_x$ (body axes), position and
    velocity of the centre of mass (platform axes), and four work accumulators (zero).
    """
    y = jnp.asarray(y, jnp.float64)
    w, u = y[:3], y[3:]
    # a horizontal reference in body axes: b1 (or b2 when b1 is nearly vertical) made horizontal
    b1 = jnp.where(jnp.abs(u[0]) < 0.9, jnp.array([1.0, 0.0, 0.0]), jnp.array([0.0, 1.0, 0.0]))
    e1 = b1 - jnp.dot(b1, u) * u
    e1 = e1 / jnp.linalg.norm(e1)
    e2 = _cross(u, e1)
    c, s = jnp.cos(heading), jnp.sin(heading)
    ex = c * e1 - s * e2
    r = contact_vector(u, body)
    x = jnp.array([0.0, 0.0, 1.0]) * (height - jnp.dot(r, u))
    v = to_platform(_cross(r, w), u, ex) if com_velocity is None else jnp.asarray(com_velocity, jnp.float64)
    return jnp.concatenate([w, u, ex, x, v, jnp.zeros(4)])


# -------------------------------------------------------------------------------------
# The event-driven integrator


class Trace(eqx.Module):
    """What `run` returns (arrays; `ContactSolution` wraps them)."""

    ys: Array  # (n, 19) states at the save times
    modes: Array  # (n,) mode at the save times
    times: Array  # (K,) transition times (inf past `count`)
    from_mode: Array  # (K,)
    to_mode: Array  # (K,)
    count: Array  # number of transitions (may exceed K: only the first K are kept)
    mode_time: Array  # (3,) time spent in each mode (s)
    impacts: Array  # number of impacts
    impact_times: Array  # (K,) their times (inf past `impacts`)
    first_lift_off: Array  # time of the first flight (s, inf if none)
    first_slip: Array  # time of the first slip (s, inf if none)
    steps: Array
    rejected: Array
    status: Array  # 0 ok, 1 max_steps reached, 2 non-finite state, 3 steps collapsed
    t_end: Array  # where the integration stopped (s)
    y_end: Array
    mode_end: Array
    h_end: Array  # the step size it would take next (s)
    kinds: Array  # (3, 3) number of mode changes from mode i to mode j (all, not only the first K)
    window_integral: Array  # integral of the spin over the window (rad), on each step's dense output
    min_event_rate: Array  # (3, 3) smallest normalised crossing rate (`_event_rate`) of the located events
    # that changed the mode from i to j (inf if none)
    min_decision_margin: Array  # smallest `_decision_margin` where a touching body may stick (inf if none)
    peak_w: Array  # (2,) max |w1|, |w2| at the steps' ends (rad/s)
    min_normal: Array  # min normal force over the contact phases at the event checks (N; 0 once it flew)
    max_demand: Array  # max friction demand |F_t| / N at the event checks (at most mu: mu once it slipped)


def _rk_dense(y, t, h, args):
    """One Dopri8 step of `field` from (t, y) over h: the new state, its error estimate
    and the step's dense output."""
    term = diffrax.ODETerm(field)
    solver = diffrax.Dopri8(scan_kind="lax")  # its stages in a lax loop: forward-mode derivatives pass
    state = solver.init(term, t, t + h, y, args)
    y1, err, info, _, _ = solver.step(term, t, t + h, y, args, state, made_jump=True)
    return y1, err, solver.interpolation_cls(t0=t, t1=t + h, **info)


def _rk(y, t, h, args):
    """`_rk_dense` without the dense output."""
    y1, err, _ = _rk_dense(y, t, h, args)
    return y1, err


#: Fractions of a step where the event functions are also checked (on the step's dense
#: output), so that a gap or a normal force that dips below zero and back within one step
#: is not missed.
_CHECKS = (0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875)


def _locate(y, t, h, args, s_ref, lo, hi, glo, ghi, fired, active=True):
    """Fraction theta of the step at which the first fired event function reaches zero,
    inside the bracket [lo, hi] (regula falsi, Illinois variant, on Runge-Kutta steps of
    the fraction's length), taken on the side where it is <= 0. With `active` False it
    returns `hi` without iterating (under `vmap`, where `lax.cond` runs both branches for
    every lane, the lanes without an event then cost no iterations)."""
    model, mode = args

    def phi(theta):
        y1, _ = _rk(y, t, theta * h, args)
        g = events(t + theta * h, y1, model, mode, s_ref)
        return jnp.min(jnp.where(fired, g, jnp.inf))

    flo = jnp.min(jnp.where(fired, glo, jnp.inf))
    fhi = jnp.minimum(jnp.min(jnp.where(fired, ghi, jnp.inf)), 0.0)

    def cond(c):
        lo, hi, flo, fhi, side, i = c
        return active & (i < 80) & (hi - lo > 1e-15 * (1.0 + jnp.abs(t) / jnp.maximum(h, 1e-300)))

    def body(c):
        lo, hi, flo, fhi, side, i = c
        m = (lo * (-fhi) + hi * flo) / jnp.where(flo - fhi > 0, flo - fhi, 1.0)
        bisect = (i % 4 == 3) | ~(flo - fhi > 0) | ~(m > lo) | ~(m < hi)
        m = jnp.where(bisect, 0.5 * (lo + hi), m)
        fm = phi(m)
        right = fm <= 0
        # Illinois: halve the value kept at the end that did not move, when it stays twice
        nflo = jnp.where(right, jnp.where(side == 1, 0.5 * flo, flo), fm)
        nfhi = jnp.where(right, fm, jnp.where(side == -1, 0.5 * fhi, fhi))
        return (
            jnp.where(right, lo, m),
            jnp.where(right, m, hi),
            nflo,
            nfhi,
            jnp.where(right, 1, -1).astype(jnp.int32),
            i + 1,
        )

    init = (lo, hi, flo, fhi, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32))
    lo, hi, *_ = jax.lax.while_loop(cond, body, init)
    return hi


_BETA, _FAC_MIN, _FAC_MAX = 0.04, 1.0 / 3.0, 6.0

#: Gauss-Legendre nodes and weights on [0, 1] (4 points: exact for the degree-7 dense output
#: of a Dopri8 step) of the window integral of the spin.
_GL_X = tuple(0.5 + 0.5 * x for x in np.polynomial.legendre.leggauss(4)[0])
_GL_W = tuple(0.5 * w for w in np.polynomial.legendre.leggauss(4)[1])


def _event_rate(gdot, h, G_slot):
    r"""How transversally an event function crossed zero: $|g'(t_e)|\,h / (\max g - \min g)$
    over the step's checks (1 for a function linear over the step; towards 0 where it only
    grazes zero, so that a small change of the state adds or removes the event)."""
    rng = jnp.max(G_slot) - jnp.min(G_slot)
    return jnp.abs(gdot) * h / jnp.where(rng > 0, rng, jnp.inf)


def _slip_speed(t, y, model):
    loc = _local(t, y, model)
    return jnp.sqrt(jnp.dot(loc.vt, loc.vt))


def _decision_margin(t, y, model):
    r"""How far a touching body's choice between rolling and slipping is from a tie:
    $|\mu N_r - |F_{r,t}|| / (\mu N_r)$ (0: friction exactly at its limit, where a small
    change of the state turns rolling into slipping or back; inf where $N_r \le 0$)."""
    mu = model.contact.mu
    N_r, margin = _friction_margin(_local(t, y, model), mu)
    ok = (N_r > 0) & (mu > 0)
    return jnp.where(ok, jnp.abs(margin) / jnp.where(ok, mu * N_r, 1.0), jnp.inf)


def run(model, y0, t0, t1, ts, rtol, atol, dtmax, max_steps: int, n_transitions: int, window=None) -> Trace:
    """Integrate the hybrid model from the full state `y0` over [t0, t1], saving at `ts`;
    with `window = (t_a, t_b)` (s) the spin is also integrated over that window."""
    y0 = jnp.asarray(y0, jnp.float64)
    t0 = jnp.asarray(t0, jnp.float64)
    t1 = jnp.asarray(t1, jnp.float64)
    ts = jnp.asarray(ts, jnp.float64)
    window = jnp.stack([t1, t1]) if window is None else jnp.asarray(window, jnp.float64)
    n = ts.shape[0]
    K = n_transitions
    mode0 = _initial_mode(t0, y0, model)

    def save(ys, modes, idx, t, y, mode):
        def c(s):
            return (s[2] < n) & (ts[jnp.minimum(s[2], n - 1)] <= t)

        def b(s):
            ys, modes, i = s
            return ys.at[i].set(y), modes.at[i].set(mode), i + 1

        return jax.lax.while_loop(c, b, (ys, modes, idx))

    ys = jnp.full((n, N_STATE), jnp.nan)
    modes = jnp.full((n,), -1, jnp.int32)
    ys, modes, idx = save(ys, modes, jnp.zeros((), jnp.int32), t0, y0, mode0)
    h0 = jnp.minimum(jnp.minimum(dtmax, 1e-3), (t1 - t0) / 16)
    inf = jnp.asarray(jnp.inf)
    carry = dict(
        t=t0,
        y=y0,
        mode=mode0,
        h=h0,
        ys=ys,
        modes=modes,
        idx=idx,
        times=jnp.full((K,), jnp.inf),
        frm=jnp.full((K,), -1, jnp.int32),
        to=jnp.full((K,), -1, jnp.int32),
        count=jnp.zeros((), jnp.int32),
        mode_time=jnp.zeros(3),
        impacts=jnp.zeros((), jnp.int32),
        impact_times=jnp.full((K,), jnp.inf),
        first_lift_off=jnp.where(mode0 == FLIGHT, t0, inf),
        first_slip=jnp.where(mode0 == SLIPPING, t0, inf),
        steps=jnp.zeros((), jnp.int32),
        rejected=jnp.zeros((), jnp.int32),
        status=jnp.zeros((), jnp.int32),
        err_old=jnp.asarray(1e-4),
        kinds=jnp.zeros((3, 3), jnp.int32),
        window_integral=jnp.zeros(()),
        min_event_rate=jnp.full((3, 3), jnp.inf),
        min_decision_margin=inf,
        peak_w=jnp.abs(y0[:2]),
        min_normal=inf,
        max_demand=jnp.zeros(()),
    )

    def cond(c):
        return (c["t"] < t1) & (c["status"] == 0)

    def step(c):
        t, y, mode = c["t"], c["y"], c["mode"]
        mu = model.contact.mu
        loc0 = _local(t, y, model)
        # a slip slower than STICK_SPEED runs along its onset direction, or sticks
        slow = (mode == SLIPPING) & (jnp.sqrt(jnp.dot(loc0.vt, loc0.vt)) < STICK_SPEED)
        onset = slow & (_friction_margin(loc0, mu)[1] < 0)
        stick_now = slow & ~onset  # friction can stop a slip this slow: it sticks here
        emode = jnp.where(onset, _ONSET, mode).astype(jnp.int32)
        args = (model, emode)
        h_prop = jax.lax.stop_gradient(c["h"])
        t_next_save = ts[jnp.minimum(c["idx"], n - 1)]
        t_target = jnp.where(c["idx"] < n, jnp.minimum(t_next_save, t1), t1)
        clipped = t + h_prop >= t_target
        h = jnp.where(clipped, t_target - t, h_prop)
        y1, err, interp = _rk_dense(y, t, h, args)
        scale = atol + rtol * jnp.maximum(jnp.abs(y), jnp.abs(y1))
        en = jnp.sqrt(jnp.mean((jax.lax.stop_gradient(err) / scale) ** 2))
        en = jnp.where(jnp.isfinite(en), en, jnp.inf)
        accept = en <= 1.0
        # step-size control: a PI controller (Hairer's DOP853, with Lund stabilisation), which
        # damps the alternation of accepted and rejected steps where stability limits the step
        en_c = jnp.maximum(jax.lax.stop_gradient(en), 1e-10)
        err_old = jax.lax.stop_gradient(c["err_old"])
        factor = jnp.where(
            accept,
            jnp.clip(0.9 * en_c ** -(1.0 / 8.0 - 0.75 * _BETA) * err_old**_BETA, _FAC_MIN, _FAC_MAX),
            jnp.clip(0.9 * en_c ** -(1.0 / 8.0 - 0.75 * _BETA), _FAC_MIN, 1.0),
        )
        h_new = jnp.where(accept & clipped, jnp.maximum(h_prop, h * factor), h * factor)
        h_new = jax.lax.stop_gradient(jnp.minimum(jnp.where(stick_now, h_prop, h_new), dtmax))
        # a slip to stop here: the step is not taken, the transition happens at t
        accept = accept & ~stick_now

        # events of the current mode on the accepted step
        s_ref = jax.lax.stop_gradient(_slip_direction(loc0, mu))
        g0 = events(t, y, model, emode, s_ref)
        # a flight starts on the platform (gap 0, separating): its touchdown is the next zero
        g0 = jnp.where((mode == FLIGHT) & (jnp.arange(2) == 0), jnp.maximum(g0, 1e-300), g0)
        gs = [events(t + c * h, interp.evaluate(t + c * h), model, emode, s_ref) for c in _CHECKS]
        G = jnp.stack([g0, *gs, events(t + h, y1, model, emode, s_ref)])  # (checks + 2, 2)
        thetas = jnp.array([0.0, *_CHECKS, 1.0])
        below = G[1:] <= 0
        # an event is armed where its function is positive; rolling's friction margin
        # also at zero (friction holds up to its limit, as `decide` says)
        armed = (g0 > 0) | ((emode == ROLLING) & (jnp.arange(2) == 1) & (g0 == 0))
        fired = armed & jnp.any(below, axis=0)
        located_event = accept & jnp.any(fired)
        any_event = located_event | stick_now
        j = jnp.argmax(jnp.any(below & fired, axis=1))  # first checked point past the event

        def with_event(_):
            located = _locate(y, t, h, args, s_ref, thetas[j], thetas[j + 1], G[j], G[j + 1], fired, located_event)
            theta = jax.lax.stop_gradient(located)
            he = theta * h
            ye, _ = _rk(y, t, he, args)
            ge = events(t + he, ye, model, emode, s_ref)
            slot = jnp.argmin(jnp.where(fired, ge, jnp.inf)).astype(jnp.int32)
            # implicit-function correction: exact value unchanged, derivative of the event time
            gfun = lambda tt, yy: events(tt, yy, model, emode, s_ref)[slot]  # noqa: E731
            f_e = field(t + he, ye, args)
            _, gdot = jax.jvp(gfun, (t + he, ye), (jnp.ones(()), f_e))
            gv = gfun(t + he, ye)
            rate = _event_rate(jax.lax.stop_gradient(gdot), h, jax.lax.stop_gradient(G[:, slot]))
            gdot = jnp.where(gdot == 0, 1.0, gdot)
            dt = -(gv - jax.lax.stop_gradient(gv)) / gdot
            # a slip stopped at STICK_SPEED: its last STICK_SPEED of slip, taken at the
            # deceleration of the stop (so the stick time is right to first order)
            last = (emode == SLIPPING) & (slot == 1) & (gdot < 0)
            dt = dt + jnp.where(last, jnp.minimum(STICK_SPEED / -gdot, 1e-6), 0.0)
            return t + he + dt, ye + f_e * dt, slot, rate

        def without(_):
            return t + h, y1, jnp.zeros((), jnp.int32), inf

        t_e, y_e, slot, rate = jax.lax.cond(located_event, with_event, without, None)
        slot = jnp.where(stick_now, 1, slot).astype(jnp.int32)
        t_new = jnp.where(accept, t_e, t)
        y_new = jnp.where(accept, y_e, y)
        t_new = jnp.where(accept & ~any_event & clipped, t_target, t_new)

        # transition
        def transition(_):
            stick = (mode == ROLLING) | ((mode == SLIPPING) & (slot == 1))
            # flight -> touchdown
            yi, rebound = impact(t_new, y_new, model)
            bounce = rebound > REBOUND_MIN
            # a rebound too slow to follow ends the bouncing: a last, plastic impact
            y_stay = _project_contact(t_new, yi, model, jnp.zeros((), bool))
            y_stay = y_stay.at[_WI].add(energy(y_stay, model) - energy(yi, model))
            y_land = jnp.where(bounce, yi, y_stay)
            m_land = jnp.where(bounce, FLIGHT, touching_mode(t_new, y_land, model))
            # contact modes: lift-off keeps the state; others decide
            lift = slot == 0
            # the contact point put back on the platform (and at rest, when the slip stops:
            # a friction impulse of at most M STICK_SPEED, booked as friction work)
            y_proj = _project_contact(t_new, y_new, model, stick)
            y_proj = y_proj.at[_WF].add(energy(y_proj, model) - energy(y_new, model))
            y_c = jnp.where(
                lift, y_new.at[_X.start + 2].set(-jnp.dot(contact_vector(y_new[_U], model.body), y_new[_U])), y_proj
            )
            m_c = jnp.where(lift, FLIGHT, decide(t_new, y_c, model, stick))
            yo = jnp.where(mode == FLIGHT, y_land, y_c)
            mo = jnp.where(mode == FLIGHT, m_land, m_c).astype(jnp.int32)
            # how close the decision between rolling and slipping came to a tie, where it is
            # not the event itself (friction at its limit is the root of rolling's event):
            # at a landing that sticks or slides, and where a slip stops
            landing = (mode == FLIGHT) & ~bounce & (_slip_speed(t_new, y_land, model) <= STICK_SPEED)
            stop = (mode == SLIPPING) & (emode == SLIPPING) & (slot == 1)
            tie = jnp.where(landing | stop, _decision_margin(t_new, yo, model), jnp.inf)
            return yo, mo, (mode == FLIGHT), tie

        y_after, mode_after, was_impact, tie = jax.lax.cond(
            any_event, transition, lambda _: (y_new, mode, jnp.zeros((), bool), inf), None
        )
        changed = any_event & (mode_after != mode)
        k = jnp.minimum(c["count"], K - 1)
        keep = changed & (c["count"] < K)
        out = dict(c)
        out["times"] = jnp.where(keep, c["times"].at[k].set(t_new), c["times"])
        out["frm"] = jnp.where(keep, c["frm"].at[k].set(mode), c["frm"])
        out["to"] = jnp.where(keep, c["to"].at[k].set(mode_after), c["to"])
        out["count"] = c["count"] + changed
        out["kinds"] = c["kinds"].at[mode, jnp.clip(mode_after, 0, 2)].add(changed.astype(jnp.int32))
        out["min_decision_margin"] = jnp.minimum(c["min_decision_margin"], tie)
        out["min_event_rate"] = (
            c["min_event_rate"].at[mode, jnp.clip(mode_after, 0, 2)].min(jnp.where(changed & located_event, rate, inf))
        )
        # the spin over the part of this step inside the window (the step's dense output,
        # 4-point Gauss-Legendre: exact for its degree-7 polynomial)
        wa = jnp.clip(t, window[0], window[1])
        wb = jnp.clip(jnp.where(accept, t_new, t), window[0], window[1])

        def window_part(_):
            pts = [interp.evaluate(wa + x * (wb - wa)) for x in _GL_X]
            return (wb - wa) * sum(w * -jnp.dot(p[_W], p[_U]) for w, p in zip(_GL_W, pts))

        out["window_integral"] = c["window_integral"] + jax.lax.cond(
            wb > wa, window_part, lambda _: jnp.zeros(()), None
        )
        # peak rates at the steps' ends; normal force and friction demand at the event checks
        # of the accepted steps (points past a fired event clamped: 0 and mu are their limits)
        out["peak_w"] = jnp.where(accept, jnp.maximum(c["peak_w"], jnp.abs(y_after[:2])), c["peak_w"])
        touching = mode != FLIGHT
        N_pts = G[:, 0]
        n_min = jnp.where(touching, jnp.maximum(jnp.min(N_pts), 0.0), 0.0)
        safe_N = jnp.where(N_pts > 0, N_pts, 1.0)
        demand_roll = jnp.max(jnp.where(N_pts > 0, jnp.minimum(mu - G[:, 1] / safe_N, mu), mu))
        demand = jnp.where(emode == ROLLING, demand_roll, jnp.where(touching, mu, 0.0))
        out["min_normal"] = jnp.where(accept, jnp.minimum(c["min_normal"], n_min), c["min_normal"])
        out["max_demand"] = jnp.where(accept, jnp.maximum(c["max_demand"], demand), c["max_demand"])
        hit = any_event & was_impact
        ki = jnp.minimum(c["impacts"], K - 1)
        out["impact_times"] = jnp.where(
            hit & (c["impacts"] < K), c["impact_times"].at[ki].set(t_new), c["impact_times"]
        )
        out["impacts"] = c["impacts"] + hit
        out["mode_time"] = c["mode_time"].at[mode].add(jnp.where(accept, t_new - t, 0.0))
        out["first_lift_off"] = jnp.where(
            changed & (mode_after == FLIGHT), jnp.minimum(c["first_lift_off"], t_new), c["first_lift_off"]
        )
        out["first_slip"] = jnp.where(
            changed & (mode_after == SLIPPING), jnp.minimum(c["first_slip"], t_new), c["first_slip"]
        )
        # save (the state before a transition at the same time is not saved)
        ys, modes, idx = save(c["ys"], c["modes"], c["idx"], jnp.where(accept, t_new, -jnp.inf), y_after, mode_after)
        out.update(ys=ys, modes=modes, idx=idx)
        out["t"] = t_new
        out["y"] = y_after
        out["mode"] = mode_after
        out["h"] = h_new
        out["err_old"] = jnp.where(accept, jnp.maximum(en_c, 1e-4), c["err_old"])
        out["steps"] = c["steps"] + 1
        out["rejected"] = c["rejected"] + (~accept & ~stick_now)
        finite = jnp.all(jnp.isfinite(y_after))
        # steps that collapse to round-off of t: the motion has no regular continuation here
        # (e.g. the Painleve paradox of a large mu: the slipping contact's normal force
        # diverges), so stop instead of spending max_steps on it
        collapsed = h_new < 1e-14 * jnp.maximum(1.0, jnp.abs(t_new))
        out["status"] = jnp.where(
            ~finite, 2, jnp.where(collapsed, 3, jnp.where(out["steps"] >= max_steps, 1, 0))
        ).astype(jnp.int32)
        out["status"] = jnp.where((out["t"] >= t1) & finite, 0, out["status"])
        return out

    c = jax.lax.while_loop(cond, step, carry)
    return Trace(
        c["ys"],
        c["modes"],
        c["times"],
        c["frm"],
        c["to"],
        c["count"],
        c["mode_time"],
        c["impacts"],
        c["impact_times"],
        c["first_lift_off"],
        c["first_slip"],
        c["steps"],
        c["rejected"],
        c["status"],
        c["t"],
        c["y"],
        c["mode"],
        c["h"],
        c["kinds"],
        c["window_integral"],
        c["min_event_rate"],
        c["min_decision_margin"],
        c["peak_w"],
        c["min_normal"],
        c["max_demand"],
    )


def _initial_mode(t, y, model):
    """Mode of the initial state: flight if above the platform or moving up from it,
    else the contact mode it can sustain."""
    loc = _local(t, y, model)
    vn = jnp.dot(loc.vc, loc.u)
    airborne = (loc.gap > 1e-12) | (vn > REBOUND_MIN)
    return jnp.where(airborne, FLIGHT, touching_mode(t, y, model)).astype(jnp.int32)


def touching_mode(t, y, model):
    """`decide` for a touching body whose slip speed is what it is (zero below `STICK_SPEED`)."""
    loc = _local(t, y, model)
    sp = jnp.sqrt(jnp.dot(loc.vt, loc.vt))
    return decide(t, y, model, sp <= STICK_SPEED)


run_jit = eqx.filter_jit(run)


# -------------------------------------------------------------------------------------
# Observables of the hybrid state


def observables(t, y, mode, model) -> dict:
    """Slip speed (m/s), normal force (N), contact force (N, platform axes), spin (rad/s)."""
    mu = model.contact.mu
    loc = _local(t, y, model)
    F = contact_force(loc, mode, mu)
    N = jnp.dot(F, loc.u)
    return dict(
        slip_speed=jnp.where(mode == SLIPPING, jnp.sqrt(jnp.dot(loc.vt, loc.vt)), 0.0),
        normal_force=N,
        contact_force=to_platform(F, loc.u, loc.ex),
        gap=loc.gap,
        spin=-jnp.dot(loc.w, loc.u),
        energy=energy(y, model),
    )


def modes_names(codes) -> np.ndarray:
    """Mode codes as names."""
    names = np.array([MODES[i] for i in range(3)] + ["not_computed"], dtype=object)
    c = np.asarray(codes)
    return names[np.where(c < 0, 3, c)]


# -------------------------------------------------------------------------------------
# The result


class ContactSolution(eqx.Module):
    """Result of `simulate` for a model with `CoulombContact`.

    **Fields** (n save times, K kept transitions):

    - `ts`: save times (s), shape (n,).
    - `ys`: $(\\omega, \\hat u)$ at the save times, shape (n, 6): the same as a rolling
        `Solution`'s, so `spin` and every function of the rolling state apply.
    - `state`: the whole hybrid state, shape (n, 19) (`rattlejax._contact` documents it).
    - `mode`: mode code at each save time (0 rolling, 1 slipping, 2 flight; `MODES`).
    - `transitions`: list of `(time_s, from_mode, to_mode)` for every mode change.
    - `slip_speed` (m/s), `normal_force` (N), `contact_force` (N, platform axes, (n, 3)),
        `gap` (m, height of the lowest point above the platform).
    - `com_position` (m), `com_velocity` (m/s): centre of mass relative to the platform,
        platform axes (x, y horizontal, z up; the platform's surface is z = 0), (n, 3).
    - `energy` (J): $\\tfrac12 M|v|^2 + \\tfrac12\\omega\\cdot I\\omega + M g z$.
    - `work`: dict of the work done so far (J) by `friction`, `drag`, `platform` and in
        `impacts`, each (n,).
    - `energy_balance` (J): energy change minus the total work, (n,); zero up to the
        solver's tolerance on every phase.
    - `mode_time`: time spent rolling, slipping and in flight (s), shape (3,).
    - `impacts`: number of touchdowns, `impact_times` (s) the first K of them;
        `first_lift_off`, `first_slip`: times (s, inf if none).
    - `stats`: solver statistics; `result`: a `LaneStatus` code (0 successful).
    """

    ts: Array
    ys: Array
    state: Array
    mode: Array
    transitions: list
    slip_speed: Array
    normal_force: Array
    contact_force: Array
    gap: Array
    com_position: Array
    com_velocity: Array
    energy: Array
    work: dict
    energy_balance: Array
    mode_time: Array
    impacts: Array
    impact_times: Array
    first_lift_off: Array
    first_slip: Array
    stats: dict
    result: Array

    @property
    def spin(self) -> Array:
        """Spin rate $n = -\\omega\\cdot\\hat u$ at the save times (rad/s)."""
        return -jnp.sum(self.ys[:, :3] * self.ys[:, 3:6], axis=-1)

    @property
    def mode_names(self) -> np.ndarray:
        """`mode` as names ("rolling", "slipping", "flight")."""
        return modes_names(self.mode)


def solution_from_trace(model, ts, tr: Trace, max_steps: int) -> ContactSolution:
    """Assemble a `ContactSolution` (host side) from a `Trace`."""
    obs = jax.vmap(lambda t, y, m: observables(t, y, m, model))(ts, tr.ys, tr.modes)
    st = tr.ys
    work = {"friction": st[:, _WF], "drag": st[:, _WD], "platform": st[:, _WP], "impacts": st[:, _WI]}
    total = st[:, _WF] + st[:, _WD] + st[:, _WP] + st[:, _WI]
    count = int(tr.count)
    kept = min(count, int(tr.times.shape[0]))
    transitions = [(float(tr.times[i]), MODES[int(tr.from_mode[i])], MODES[int(tr.to_mode[i])]) for i in range(kept)]
    status = int(tr.status)
    from ._integrate import LaneStatus, _code

    code = [
        _code(LaneStatus.successful),
        _code(LaneStatus.max_steps_reached),
        _code(LaneStatus.nonfinite_state),
        _code(LaneStatus.dt_min_reached),
    ][status]
    return ContactSolution(
        ts=ts,
        ys=st[:, :6],
        state=st,
        mode=tr.modes,
        transitions=transitions,
        slip_speed=obs["slip_speed"],
        normal_force=obs["normal_force"],
        contact_force=obs["contact_force"],
        gap=obs["gap"],
        com_position=st[:, _X],
        com_velocity=st[:, _V],
        energy=obs["energy"],
        work=work,
        energy_balance=obs["energy"] - obs["energy"][0] - total,
        mode_time=tr.mode_time,
        impacts=tr.impacts,
        impact_times=tr.impact_times[: min(int(tr.impacts), int(tr.impact_times.shape[0]))],
        first_lift_off=tr.first_lift_off,
        first_slip=tr.first_slip,
        stats={
            "num_steps": int(tr.steps),
            "num_accepted_steps": int(tr.steps - tr.rejected),
            "num_rejected_steps": int(tr.rejected),
            "max_steps": max_steps,
            "num_transitions": count,
            "transitions_kept": kept,
        },
        result=jnp.asarray(code, jnp.int32),
    )


def simulate_contact(model, y0, t0, t1, ts, rtol, atol, dtmax, max_steps, max_transitions, throw) -> ContactSolution:
    """`simulate` for a model with `CoulombContact` (validated inputs; see `simulate`)."""
    y0 = jnp.asarray(y0, jnp.float64)
    if y0.shape == (6,):
        y0 = contact_state(y0, model.body)
    f = lambda x: jnp.asarray(x, jnp.float64)  # noqa: E731  (traced: no recompile per value)
    tr = run_jit(model, y0, f(t0), f(t1), ts, f(rtol), f(atol), f(dtmax), max_steps, max_transitions)
    sol = solution_from_trace(model, ts, tr, max_steps)
    if throw and int(sol.result) != 0:
        from ._integrate import STATUS_MEANINGS

        why = ""
        if int(tr.status) == 3 and int(tr.mode_end) == SLIPPING:
            loc = _local(tr.t_end, tr.y_end, model)
            s_dir = _slip_direction(loc, model.contact.mu)
            D = float(jnp.dot(loc.u, loc.W @ (loc.u - model.contact.mu * s_dir)) / jnp.dot(loc.u, loc.W @ loc.u))
            if D < 0.05:
                why = (
                    f"; the slip reached the Painleve paradox (normal mobility {D:.3g} of its frictionless value: "
                    "with this mu the rigid contact has no consistent normal force); lower mu"
                )
        raise RuntimeError(
            f"simulate with CoulombContact stopped at t = {float(tr.t_end):.6g} s of [{float(t0):.6g}, {float(t1):.6g}]: "
            f"{STATUS_MEANINGS[int(sol.result)]} (max_steps = {max_steps}){why}"
        )
    return sol


def check_contact_state(y0, name: str = "y0") -> None:
    """A rolling state (6,) or a full `contact_state` (19,): finite, unit vertical (and a
    unit, horizontal heading vector).

    **Raises:** `ValueError` naming the parameter and what is wrong."""
    from ._checks import as_real, check_state

    a = as_real(name, y0)
    shape = tuple(np.shape(y0)) if a is None else a.shape
    if shape == (6,):
        check_state(y0, name=name)
        return
    if shape != (N_STATE,):
        raise ValueError(
            f"{name} must be a rolling state (w1, w2, w3, u1, u2, u3), shape (6,), or a full state from "
            f"rattlejax.contact_state, shape ({N_STATE},); got shape {shape}"
        )
    if a is None:
        return
    if not np.all(np.isfinite(a)):
        raise ValueError(
            f"{name} must be finite, got {a[~np.isfinite(a)][0]!r} at index {int(np.argmin(np.isfinite(a)))}"
        )
    u, ex = a[3:6], a[6:9]
    if abs(np.linalg.norm(u) - 1) > 1e-6 or abs(np.linalg.norm(ex) - 1) > 1e-6 or abs(u @ ex) > 1e-6:
        raise ValueError(
            f"{name}[3:6] (the vertical) and {name}[6:9] (the heading) must be orthogonal unit vectors, got "
            f"|u| = {np.linalg.norm(u):.9g}, |e_x| = {np.linalg.norm(ex):.9g}, u . e_x = {u @ ex:.3g}"
        )
