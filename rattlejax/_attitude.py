r"""Full attitude, heading, spin angle and ground track: an optional extended state.

The default model (`vector_field`, `simulate`) carries only $(\omega, \hat u)$, six
numbers, which is all the rolling dynamics need. This module adds what those six
numbers cannot tell: which way the body points on the platform (its heading), how far
it has turned (the cumulative spin angle, the rotor angle of a harvester) and where it
has rolled to (the path of the contact point and of the centre of mass over the
platform). It is an extension, not a second model: its $(\omega, \hat u)$ part is
`rattlejax.vector_field` itself.

**Frames.** The inertial (platform) frame is $(\hat x_1, \hat y_1, \hat z_1)$ with
$\hat x_1, \hat y_1$ horizontal and $\hat z_1 = -\hat u$ pointing *down*, right-handed
($\hat x_1\times\hat y_1 = \hat z_1$). This is the choice under which the body frame
of `Rattleback` (with $b_3$ down at upright rest) coincides with the inertial frame at
upright rest with zero heading, and under which a rotation about $\hat z_1$ is
measured in the same sense as `spin_rate` $n = -\omega\cdot\hat u = \omega\cdot\hat z_1$.
Ground-track coordinates $(X, Y)$ are along $(\hat x_1, \hat y_1)$; seen from above,
$+Y$ is clockwise from $+X$.

**Extended state** (15 numbers):

$$z = (\omega, \hat u, \hat x_1, \hat y_1, X, Y, \phi),$$

where $\hat x_1, \hat y_1$ are body-frame components of the inertial horizontal axes
(paper eq. udot), $(X, Y)$ the horizontal position of the centre of mass on the platform
(m) and $\phi$ the cumulative spin angle (rad):

$$\dot{\hat x}_1 = \hat x_1\times\omega,\quad \dot{\hat y}_1 = \hat y_1\times\omega,\quad
\dot X = \hat x_1\cdot v,\quad \dot Y = \hat y_1\cdot v,\quad \dot\phi = n = -\omega\cdot\hat u,$$

with $v = r\times\omega$ the centre-of-mass velocity in body axes (no slip: the
contact point is at rest, $v + \omega\times r = 0$).

**Why the paper's $\hat x_1, \hat y_1$ and not a unit quaternion.** The state already
holds $\hat u = -\hat z_1$, the third row of the attitude matrix. A quaternion would
hold the vertical a second time, and the two copies would drift apart at the solver's
tolerance, so $\hat u$ in the dynamics and $\hat u$ implied by the attitude would
disagree. With $\hat x_1, \hat y_1$ the attitude matrix is exactly
$R = [\hat x_1; \hat y_1; -\hat u]$ (rows; body to inertial components,
$p_{\rm inertial} = R\,p_{\rm body}$), all three rows obey the same linear equation
$\dot e = e\times\omega$ as $\hat u$, and $R R^T = E$ is a free accuracy diagnostic
(`AttitudeSolution.orthonormality_error`). The cost, six extra numbers instead of four,
is irrelevant next to the 3x3 solve in `vector_field`. The exact flow keeps $R$
orthogonal; the integrator keeps it to its tolerance (no projection is applied).

**Step-size control.** By default the error norm looks at all 15 components
(`error_control="all"`), so the attitude and track are controlled like the dynamics and
the $(\omega, \hat u)$ part agrees with `simulate` to the solver tolerance (the step
sequences differ slightly). `error_control="core"` controls $(\omega, \hat u)$ only:
the solve then takes exactly `simulate`'s steps and its $(\omega, \hat u)$ equal
`simulate`'s to rounding, but nothing then limits the step where $(\omega, \hat u)$ is
constant (a pure upright spin takes one huge step and the heading is off by 1e-4 rad
after 1 s, measured in `docs/attitude.md`); use it only for comparisons.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Float

from ._body import Rattleback
from ._checks import check_state
from ._dynamics import Model, contact_vector, vector_field
from ._integrate import Adaptive, default_dtmax
from ._simulate import check_solver_options, prepare_times, raise_on_failure, solve_trajectory, solver_stats
from ._validate import check_model

#: Number of components of the extended state.
N_ATTITUDE_STATE = 15


def attitude_vector_field(t: Float[ArrayLike, ""], z: Float[Array, 15], model: Model) -> Float[Array, 15]:
    r"""Time derivative of the extended state $(\omega, \hat u, \hat x_1, \hat y_1, X, Y, \phi)$.

    The $(\omega, \hat u)$ part is `rattlejax.vector_field(t, z[:6], model)`; the rest is
    kinematics (paper eq. udot for $\hat x_1, \hat y_1$; no slip for $X, Y$; the spin
    rate for $\phi$), see the module docstring. Single state, single model: `jax.vmap`
    it for batches. Signature as diffrax expects (`args = model`).

    **Arguments:**

    - `t`: time in s.
    - `z`: extended state, shape (15,).
    - `model`: a `Model`.

    **Returns:**

    $dz/dt$, shape (15,).
    """
    y = z[:6]
    w, u = z[:3], z[3:6]
    x1, y1 = z[6:9], z[9:12]
    dy = vector_field(t, y, model)
    r = contact_vector(u, model.body)
    v = jnp.cross(r, w)  # centre-of-mass velocity, body axes
    return jnp.concatenate(
        [
            dy,
            jnp.cross(x1, w),
            jnp.cross(y1, w),
            jnp.stack([jnp.dot(x1, v), jnp.dot(y1, v), -jnp.dot(w, u)]),
        ]
    )


def attitude_state(
    y0: Float[ArrayLike, 6],
    body: Rattleback,
    *,
    heading: float = 0.0,
    contact: tuple[float, float] | ArrayLike = (0.0, 0.0),
) -> Float[Array, 15]:
    r"""Extend a 6-state $(\omega, \hat u)$ to the 15-state of `attitude_vector_field`.

    The horizontal axes are built from the heading: $\hat x_1$ is the horizontal
    projection of $b_1$ turned by `-heading` about the downward vertical, so that the
    heading of the body (`heading_angle`) starts at `heading`. The centre of mass is
    placed so that the contact point starts at `contact`; the spin angle starts at 0.

    **Arguments:**

    - `y0`: state $(\omega, \hat u)$, shape (6,), e.g. from `upright_state`.
    - `body`: the `Rattleback` (for the contact point).
    - `heading`: initial heading in rad, measured about the downward vertical from
        $\hat x_1$ towards $\hat y_1$ (the sense of `spin_rate`).
    - `contact`: initial contact point $(X, Y)$ on the platform in m.

    **Returns:**

    The extended state, shape (15,).

    **Raises:**

    `ValueError` if `y0` is not a valid state, if $b_1$ is (nearly) vertical so that
    the heading is undefined, or if `heading` / `contact` are not finite.
    """
    check_state(y0)
    y0 = np.asarray(y0, dtype=np.float64)
    psi = float(heading)
    c = np.asarray(contact, dtype=np.float64)
    if not np.isfinite(psi):
        raise ValueError(f"heading must be finite (rad), got {heading!r}")
    if c.shape != (2,) or not np.all(np.isfinite(c)):
        raise ValueError(f"contact must be two finite numbers (X, Y) in m, got {contact!r}")
    u = y0[3:] / np.linalg.norm(y0[3:])
    e1 = np.array([1.0, 0.0, 0.0])
    p = e1 - (e1 @ u) * u
    norm_p = np.linalg.norm(p)
    if norm_p < 1e-6:
        raise ValueError("the body's b1 axis is vertical: its heading is undefined (choose another tilt)")
    xa = p / norm_p
    ya = np.cross(-u, xa)  # z1 x x1 = y1 with z1 = -u
    cs, sn = np.cos(psi), np.sin(psi)
    x1 = cs * xa - sn * ya
    y1 = sn * xa + cs * ya
    r = np.asarray(contact_vector(jnp.asarray(u), body))
    com = c - np.array([x1 @ r, y1 @ r])
    return jnp.asarray(np.concatenate([y0, x1, y1, com, [0.0]]))


def heading_angle(x1: Float[Array, "... 3"], y1: Float[Array, "... 3"]) -> Float[Array, ...]:
    r"""Heading of the body, wrapped to $(-\pi, \pi]$ (rad).

    The angle of the horizontal projection of $b_1$, about the downward vertical from
    $\hat x_1$ towards $\hat y_1$: $\psi = \operatorname{atan2}(\hat y_{1,1}, \hat x_{1,1})$
    (the inertial components of $b_1$ are the first body components of $\hat x_1$ and
    $\hat y_1$). `AttitudeSolution.heading` is its continuous (unwrapped) version.
    """
    return jnp.arctan2(y1[..., 0], x1[..., 0])


def _unwrap_along(psi: Array, phi: Array) -> Array:
    """Unwrap the wrapped heading `psi` using the spin angle `phi` as the reference.

    Each save interval's heading change is taken as the spin-angle change plus the
    wrapped difference, so sampling need only resolve the (small) difference between
    heading rate and spin rate, not the spin itself.
    """
    dpsi = jnp.diff(psi)
    dphi = jnp.diff(phi)
    dev = jnp.mod(dpsi - dphi + jnp.pi, 2 * jnp.pi) - jnp.pi
    start = psi[:1]
    return jnp.concatenate([start, start + jnp.cumsum(dphi + dev)])


class AttitudeSolution(eqx.Module):
    r"""Result of `simulate_attitude`: the motion with its attitude and ground track.

    **Fields:**

    - `ts`: save times (s), shape (n,).
    - `zs`: extended states $(\omega, \hat u, \hat x_1, \hat y_1, X, Y, \phi)$, shape (n, 15).
    - `stats`: solver statistics (as `Solution.stats`).
    - `result`: the diffrax `RESULTS` value.

    Properties give the observables: `ys`, `w`, `u`, `x1`, `y1`, `attitude`, `com_xy`,
    `spin_angle`, `spin`, `heading`; `contact_xy(body)`, `com_height(body)`,
    `orthonormality_error`.
    """

    ts: Float[Array, " n"]
    zs: Float[Array, "n 15"]
    stats: dict
    result: diffrax.RESULTS

    @property
    def ys(self) -> Float[Array, "n 6"]:
        """The 6-state $(\\omega, \\hat u)$, as `Solution.ys`."""
        return self.zs[:, :6]

    @property
    def w(self) -> Float[Array, "n 3"]:
        """Angular velocity in body axes (rad/s)."""
        return self.zs[:, :3]

    @property
    def u(self) -> Float[Array, "n 3"]:
        """Upward vertical in body axes."""
        return self.zs[:, 3:6]

    @property
    def x1(self) -> Float[Array, "n 3"]:
        """Inertial $\\hat x_1$ in body axes."""
        return self.zs[:, 6:9]

    @property
    def y1(self) -> Float[Array, "n 3"]:
        """Inertial $\\hat y_1$ in body axes."""
        return self.zs[:, 9:12]

    @property
    def attitude(self) -> Float[Array, "n 3 3"]:
        r"""Attitude matrix $R = [\hat x_1; \hat y_1; -\hat u]$ (rows): $p_{\rm inertial} = R\,p_{\rm body}$."""
        return jnp.stack([self.x1, self.y1, -self.u], axis=-2)

    @property
    def com_xy(self) -> Float[Array, "n 2"]:
        """Horizontal position $(X, Y)$ of the centre of mass on the platform (m)."""
        return self.zs[:, 12:14]

    @property
    def spin_angle(self) -> Float[Array, " n"]:
        r"""Cumulative spin angle $\phi = \int n\,dt$ (rad), the rotor angle of a harvester."""
        return self.zs[:, 14]

    @property
    def spin(self) -> Float[Array, " n"]:
        """Spin rate $n = -\\omega\\cdot\\hat u$ (rad/s)."""
        return -jnp.sum(self.w * self.u, axis=-1)

    @property
    def heading(self) -> Float[Array, " n"]:
        r"""Continuous heading $\psi$ of $b_1$ (rad), same sense as `spin_angle`.

        $\dot\psi$ equals the spin rate only on average: with roll $\varphi$ and pitch
        $\theta$ (Z-Y-X angles about the downward vertical), $n = \dot\psi - \dot\varphi\sin\theta$,
        so rocking adds a bounded oscillation (and a slow geometric drift) to
        $\psi - \phi$.
        """
        return _unwrap_along(heading_angle(self.x1, self.y1), self.spin_angle)

    def contact_xy(self, body: Rattleback) -> Float[Array, "n 2"]:
        """Horizontal position of the contact point on the platform (m): $(X, Y) + (\\hat x_1\\cdot r, \\hat y_1\\cdot r)$."""
        r = jax.vmap(contact_vector, in_axes=(0, None))(self.u, body)
        return self.com_xy + jnp.stack([jnp.sum(self.x1 * r, -1), jnp.sum(self.y1 * r, -1)], -1)

    def com_height(self, body: Rattleback) -> Float[Array, " n"]:
        """Height of the centre of mass above the platform, $-r\\cdot\\hat u$ (m)."""
        r = jax.vmap(contact_vector, in_axes=(0, None))(self.u, body)
        return -jnp.sum(r * self.u, -1)

    @property
    def orthonormality_error(self) -> Float[Array, " n"]:
        """$\\max_{ij} |R R^T - E|_{ij}$ at each save time: the attitude's drift from a rotation."""
        R = self.attitude
        return jnp.max(jnp.abs(R @ jnp.swapaxes(R, -1, -2) - jnp.eye(3)), axis=(-1, -2))


def _core_norm(x):
    return optx.rms_norm(x[:6])


def simulate_attitude(
    model: Model,
    y0: Float[ArrayLike, 6],
    t1: float,
    *,
    heading0: float = 0.0,
    contact0: tuple[float, float] = (0.0, 0.0),
    t0: float = 0.0,
    ts: Float[ArrayLike, " n"] | None = None,
    n_save: int = 1001,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    solver: diffrax.AbstractSolver | None = None,
    dtmax: float | None = None,
    max_steps: int = 1_000_000,
    error_control: str = "all",
    throw: bool = True,
) -> AttitudeSolution:
    r"""Integrate the rattleback with its full attitude and ground track (diffrax, adaptive).

    Same integration as `simulate` (same solver, tolerances and `dtmax` defaults), on the
    15-state of `attitude_vector_field`. The returned `ys` equal `simulate(...).ys` to the
    solver tolerance (to rounding with `error_control="core"`, see the module docstring).

    **Arguments:**

    - `model`: a `Model` with a single body. This function validates its inputs eagerly
        and is not meant to be traced; for batches use `simulate` (sweeps) or
        `jax.vmap` over `attitude_vector_field` in your own diffrax solve.
    - `y0`: initial state $(\omega, \hat u)$, shape (6,), e.g. from `upright_state`.
    - `t1`: final time (s).
    - `heading0`: initial heading (rad), see `attitude_state`.
    - `contact0`: initial contact point $(X, Y)$ on the platform (m).
    - `t0`: initial time (s).
    - `ts`: save times (s); default `n_save` equally spaced points in $[t_0, t_1]$. Save
        densely for smooth ground tracks and animations (`heading` is unwrapped with the
        spin angle as reference, so it needs no particular sampling).
    - `n_save`: number of save points when `ts` is not given.
    - `rtol`, `atol`: tolerances of the PID controller.
    - `solver`: a diffrax solver (default `diffrax.Dopri8()`).
    - `dtmax`: largest step (s); default a tenth of a `Sinusoid` base's period.
    - `max_steps`: step limit.
    - `error_control`: `"all"` (default: error norm on all 15 components) or `"core"`
        (on $(\omega, \hat u)$ only: `simulate`'s exact steps, attitude uncontrolled).
    - `throw`: raise on solver failure (default); else see `AttitudeSolution.result`.

    **Returns:**

    An `AttitudeSolution`.

    **Raises:**

    - `ValueError` for invalid inputs, before compilation.
    - `RuntimeError` if the solver fails and `throw`.
    """
    check_model(model)
    from ._contact_law import is_coulomb

    if is_coulomb(model.contact):
        raise ValueError(
            f"simulate_attitude integrates the rolling model only, got model.contact = "
            f"{type(model.contact).__name__}(mu={np.asarray(getattr(model.contact, 'mu', np.nan))}): "
            "use rattlejax.simulate, whose ContactSolution has the heading, centre-of-mass position and "
            "velocity of a body that slips and flies"
        )
    check_state(y0)
    check_solver_options(rtol, atol, max_steps)
    if error_control not in ("core", "all"):
        raise ValueError(f"error_control must be 'core' or 'all', got {error_control!r}")
    if np.ndim(model.body.mass) != 0:
        raise ValueError("simulate_attitude takes a single body (scalar mass); use simulate for batches")
    ts = prepare_times(t0, t1, ts, n_save)
    if ts.shape[0] < 2:
        raise ValueError("ts must hold at least 2 times")
    z0 = attitude_state(y0, model.body, heading=heading0, contact=contact0)
    if dtmax is None:
        dtmax = default_dtmax(model.base)
    out = solve_trajectory(
        attitude_vector_field,
        model,
        z0,
        jnp.asarray(t0, dtype=jnp.float64),
        jnp.asarray(t1, dtype=jnp.float64),
        ts,
        Adaptive(
            rtol,
            atol,
            dtmax,
            diffrax.Dopri8() if solver is None else solver,
            _core_norm if error_control == "core" else optx.rms_norm,
        ),
        max_steps,
        None,
    )
    if throw:
        raise_on_failure(out, max_steps)
    return AttitudeSolution(out.ts, out.ys, solver_stats(out, max_steps), out.result)


# ----------------------------------------------------------------------------------
# Ground track: bounding radii


def _circle_two(a, b):
    c = 0.5 * (a + b)
    return c, np.linalg.norm(a - c)


def _circle_three(a, b, c):
    ax, ay = a
    bx, by = b
    cx, cy = c
    d = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    if abs(d) < 1e-300:  # collinear: the widest pair
        pairs = [_circle_two(a, b), _circle_two(a, c), _circle_two(b, c)]
        return max(pairs, key=lambda p: p[1])
    a2, b2, c2 = ax * ax + ay * ay, bx * bx + by * by, cx * cx + cy * cy
    ux = (a2 * (by - cy) + b2 * (cy - ay) + c2 * (ay - by)) / d
    uy = (a2 * (cx - bx) + b2 * (ax - cx) + c2 * (bx - ax)) / d
    centre = np.array([ux, uy])
    return centre, np.linalg.norm(a - centre)


def _min_enclosing_circle(pts: np.ndarray) -> tuple[np.ndarray, float]:
    """Smallest circle enclosing 2-D points (Welzl's incremental algorithm, on the hull)."""
    pts = np.unique(np.asarray(pts, dtype=np.float64), axis=0)
    if len(pts) >= 4:
        try:
            from scipy.spatial import ConvexHull

            pts = pts[ConvexHull(pts).vertices]
        except Exception:  # degenerate (collinear) sets: use all points
            pass
    pts = pts[np.random.default_rng(0).permutation(len(pts))]
    if len(pts) == 1:
        return pts[0].copy(), 0.0
    eps = 1e-12 * max(1.0, float(np.max(np.abs(pts))))
    c, r = _circle_two(pts[0], pts[1])
    for i in range(2, len(pts)):
        if np.linalg.norm(pts[i] - c) <= r + eps:
            continue
        c, r = pts[i].copy(), 0.0
        for j in range(i):
            if np.linalg.norm(pts[j] - c) <= r + eps:
                continue
            c, r = _circle_two(pts[i], pts[j])
            for k in range(j):
                if np.linalg.norm(pts[k] - c) > r + eps:
                    c, r = _circle_three(pts[i], pts[j], pts[k])
    return c, float(r)


def bounding_radius(
    xy: Float[ArrayLike, "n 2"], center: tuple[float, float] | ArrayLike | None = None
) -> tuple[float, np.ndarray]:
    """Radius of the smallest circle about `center` (or of any centre) holding a 2-D path.

    **Arguments:**

    - `xy`: points (m), shape (n, 2), e.g. `AttitudeSolution.contact_xy(body)`.
    - `center`: centre (m); `None` for the smallest enclosing circle (exact, Welzl).

    **Returns:**

    `(radius, center)` in m.

    **Raises:**

    `ValueError` if `xy` is not a non-empty finite (n, 2) array.
    """
    p = np.asarray(xy, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] == 0 or not np.all(np.isfinite(p)):
        raise ValueError(f"xy must be a non-empty finite array of shape (n, 2), got shape {p.shape}")
    if center is None:
        c, r = _min_enclosing_circle(p)
        return r, c
    c = np.asarray(center, dtype=np.float64)
    if c.shape != (2,) or not np.all(np.isfinite(c)):
        raise ValueError(f"center must be two finite numbers in m, got {center!r}")
    return float(np.max(np.linalg.norm(p - c, axis=1))), c


def footprint_radius(
    sol: AttitudeSolution,
    body: Rattleback,
    center: tuple[float, float] | ArrayLike = (0.0, 0.0),
    n_dirs: int = 720,
) -> float:
    r"""Largest horizontal distance from `center` reached by any point of the body (m).

    The body is taken as the full ellipsoid (centre at $-h\,b_3$ from the centre of mass),
    a slight over-estimate for the paper's semi-ellipsoid once it tilts. For each save
    time and each horizontal direction $d$ the farthest point is the ellipsoid centre
    plus its support $\sqrt{\sum_i a_i^2 (d_x \hat x_{1,i} + d_y \hat y_{1,i})^2}$; this is
    the radius of a round hole centred at `center` that the body never touches
    (between save times it can exceed the value by the motion in one save interval).

    **Arguments:**

    - `sol`: an `AttitudeSolution`.
    - `body`: its `Rattleback`.
    - `center`: hole centre on the platform (m); default the initial contact point of
        `simulate_attitude` (the origin).
    - `n_dirs`: number of directions sampled (the error is about
        $a_1 (\pi/n_{dirs})^2/2$).

    **Returns:**

    The radius in m.
    """
    if not (isinstance(n_dirs, int) and n_dirs >= 8):
        raise ValueError(f"n_dirs must be an int >= 8, got {n_dirs!r}")
    c = np.asarray(center, dtype=np.float64)
    if c.shape != (2,) or not np.all(np.isfinite(c)):
        raise ValueError(f"center must be two finite numbers in m, got {center!r}")
    x1, y1 = np.asarray(sol.x1), np.asarray(sol.y1)
    h = float(body.com_offset)
    a2 = np.asarray(body.semi_axes) ** 2
    # ellipsoid centre: COM + R(-h e3); horizontal components: -h (x1_3, y1_3)
    cen = np.asarray(sol.com_xy) - h * np.stack([x1[:, 2], y1[:, 2]], -1) - c
    th = np.linspace(0.0, 2 * np.pi, n_dirs, endpoint=False)
    dx, dy = np.cos(th), np.sin(th)
    db = dx[None, :, None] * x1[:, None, :] + dy[None, :, None] * y1[:, None, :]  # (n, dirs, 3)
    support = np.sqrt(np.sum(a2 * db**2, -1))
    reach = cen[:, None, 0] * dx + cen[:, None, 1] * dy + support
    return float(np.max(reach))


def ground_track_report(sol: AttitudeSolution, body: Rattleback) -> dict:
    """Bounding radii of a run's ground track, for sizing a harvester's hole (m).

    **Arguments:**

    - `sol`: an `AttitudeSolution` (its initial contact point is taken as the hole centre).
    - `body`: its `Rattleback`.

    **Returns:**

    A dict: `contact_radius` and `com_radius` (about the initial contact point),
    `contact_min_radius` with `contact_min_center` (smallest enclosing circle of the
    contact path), `footprint_radius` (the whole body, about the initial contact point),
    `path_length` of the contact point, `final_spin`, `spin_angle`, `heading_change`.
    """
    cxy = np.asarray(sol.contact_xy(body))
    c0 = cxy[0]
    r_c, _ = bounding_radius(cxy, c0)
    r_m, _ = bounding_radius(np.asarray(sol.com_xy), c0)
    r_min, c_min = bounding_radius(cxy)
    head = np.asarray(sol.heading)
    return {
        "contact_radius": r_c,
        "com_radius": r_m,
        "contact_min_radius": r_min,
        "contact_min_center": [float(c_min[0]), float(c_min[1])],
        "footprint_radius": footprint_radius(sol, body, c0),
        "path_length": float(np.sum(np.linalg.norm(np.diff(cxy, axis=0), axis=1))),
        "final_spin": float(sol.spin[-1]),
        "spin_angle": float(sol.spin_angle[-1]),
        "heading_change": float(head[-1] - head[0]),
    }
