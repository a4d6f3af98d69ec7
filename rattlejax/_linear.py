r"""Linear analysis about upright rest and steady spin (paper section 4).

Closed form (paper eqs. df1dufull, jacobian, Ju12, characteristic, eigenequation),
corrected and extended to the centre-of-mass offset $h$. With $c = a_3 - h$ the
centre-of-mass height at rest, the restoring torque is, to first order in $\delta u$,

$$\frac{\partial (M g\, r\times\hat u)}{\partial \hat u}\Big|_{u_0} = Mg
\begin{pmatrix}0 & a_2^2/a_3 - c & 0\\ c - a_1^2/a_3 & 0 & 0\\ 0&0&0\end{pmatrix},$$

and $I'(u_0) = I + M\,\mathrm{diag}(c^2, c^2, 0)$, whose determinant is
$I_3\,[(I_1 + Mc^2)(I_2 + Mc^2) - I_{12}^2]$. The paper prints
$I_3(I_1+Ma_3^2)(I_2+Ma_3^2) - I_{12}^2$, which adds kg^3 m^6 to kg^2 m^4: the
$I_{12}^2$ term must be multiplied by $I_3$ too (its numerator already carries the
factor $I_3$, so the correct $J$ has no $I_3$ at all).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Complex, Float

from ._body import Rattleback
from ._checks import check_finite, check_positive, check_scalar, check_state, check_trailing_shape
from ._constants import G
from ._dynamics import Model, vector_field
from ._validate import check_body, check_model


def _check_body_g(body, g):
    """Eager checks of a body and gravity (tracers skipped: the functions stay traceable).

    An unstable upright body is a valid input here (its frequencies are NaN, its
    eigenvalues real), so no `UnstableUprightWarning`.
    """
    check_body(body, warn_unstable=False)
    check_positive("g", g, "m/s^2")


def _check_single(body, fn: str):
    """`fn` takes one body: refuse a batched one (shapes are static, so this also runs under tracing)."""
    batched = [
        name
        for name, nd in (("mass", 0), ("semi_axes", 1), ("principal_inertia", 1), ("delta", 0), ("com_offset", 0))
        if jnp.ndim(getattr(body, name)) > nd
    ]
    if batched:
        raise ValueError(
            f"{fn} takes a single body, got a batch ({', '.join(batched)} carry a batch axis); "
            f"use jax.vmap({fn})(bodies) for a batch"
        )


def jacobian(model: Model, y: Float[Array, 6], t: float = 0.0) -> Float[Array, "6 6"]:
    """The 6x6 Jacobian $\\partial F/\\partial y$ of `vector_field` at state `y`, by `jax.jacfwd`.

    **Arguments:**

    - `model`: a `Model` (its excitation is evaluated at time `t`).
    - `y`: state, shape (6,).
    - `t`: time in s (default 0).

    **Returns:**

    Shape (6, 6).

    **Raises:**

    `TypeError` / `ValueError` for an invalid model (`rattlejax._validate.check_model`),
    a state that is not shape (6,), finite and with a unit vertical, or a non-finite `t`
    (concrete inputs only: under `jit`/`vmap`/`grad` nothing is checked).
    """
    check_model(model, warn_unstable=False)
    _check_single(model.body, "jacobian")
    check_state(y, name="y")
    check_scalar("t", t, "s")
    check_finite("t", t, "s")
    return jax.jacfwd(vector_field, argnums=1)(jnp.asarray(t, jnp.float64), jnp.asarray(y, jnp.float64), model)


def _restoring_block(body: Rattleback, g):
    """Return $J_u$, the 2x2 block $\\partial(\\dot\\omega_1, \\dot\\omega_2)/\\partial(u_1, u_2)$."""
    a1, a2, a3 = (body.semi_axes[..., i] for i in range(3))
    c = a3 - body.com_offset
    M = body.mass
    I = body.inertia_matrix
    i1, i2, i12 = I[..., 0, 0], I[..., 1, 1], I[..., 0, 1]
    alpha = a2**2 / a3 - c  # roll: radius of curvature minus centre-of-mass height
    beta = c - a1**2 / a3  # pitch: minus the same for the b1 direction
    # per unit mass, so that neither M^2 nor 1/M^2 over- or underflows (mass 1e300 or 1e-300)
    q1 = i1 / M + c**2
    q2 = i2 / M + c**2
    q12 = i12 / M
    s = g / (q1 * q2 - q12**2)
    return s * jnp.stack([jnp.stack([-q12 * beta, q2 * alpha], -1), jnp.stack([q1 * beta, -q12 * alpha], -1)], -2)


def coupled_is_fast(s_fast, s_slow):
    r"""The one rule that names the coupled mode (used by `mode_frequencies`, `modes` and
    everything built on them): the slow mode is coupled only where its spin sensitivity
    $|\partial\,\mathrm{Re}\,\lambda/\partial n|$ exceeds the fast mode's beyond round-off;
    on a tie (an aligned body, $\delta = 0$ or $\pi/2$, where both vanish) or where a
    sensitivity is not finite, the fast mode is coupled, the limit $\delta \to 0$ of the
    paper's Rattleback-I."""
    a, b = jnp.abs(s_fast), jnp.abs(s_slow)
    slow = jnp.isfinite(a) & jnp.isfinite(b) & (b > a * (1 + 1e-9) + 1e-14)
    return ~slow


def jacobian_analytic(body: Rattleback, g: float = G) -> Float[Array, "6 6"]:
    r"""Closed-form Jacobian at upright rest $y_0 = (0, 0, 0, 0, 0, -1)$ (paper eq. jacobian).

    Conservative model on a fixed platform; entries $J_{u_i}^{(j)}$ from the corrected
    eq. Ju12, extended to the centre-of-mass offset $h$ (module docstring).

    **Arguments:**

    - `body`: a `Rattleback`.
    - `g`: gravitational acceleration in m/s^2.

    **Returns:**

    Shape (6, 6).

    **Raises:**

    `TypeError` / `ValueError` for an invalid body (`rattlejax.check_body`) or `g <= 0`
    (concrete inputs only); `ValueError` for a batch of bodies (use `jax.vmap`).
    """
    _check_body_g(body, g)
    _check_single(body, "jacobian_analytic")
    Ju = _restoring_block(body, jnp.asarray(g, jnp.float64))
    J = jnp.zeros((6, 6), dtype=jnp.float64)
    J = J.at[0:2, 3:5].set(Ju)
    J = J.at[3, 1].set(1.0)
    J = J.at[4, 0].set(-1.0)
    return J


def lambda_squared(body: Rattleback, g):
    """The two roots $\\lambda^2$ of the biquadratic (paper eq. characteristic)."""
    Ju = _restoring_block(body, g)
    j11, j12, j21, j22 = Ju[..., 0, 0], Ju[..., 0, 1], Ju[..., 1, 0], Ju[..., 1, 1]
    tr = j21 - j12
    det = j11 * j22 - j12 * j21
    disc = jnp.sqrt((j21 + j12) ** 2 - 4 * j11 * j22 + 0j)
    return 0.5 * (tr + disc), 0.5 * (tr - disc), det


def rest_eigenvalues(body: Rattleback, g: float = G) -> Float[Array, 6]:
    """The six eigenvalues at upright rest from the closed form (paper eq. eigenequation).

    Ordered $(0, +\\lambda_a, -\\lambda_a, +\\lambda_b, -\\lambda_b, 0)$ with $|\\lambda_a| \\ge |\\lambda_b|$;
    purely imaginary for a stable upright body. Complex, shape (6,).

    **Raises:**

    `TypeError` / `ValueError` for an invalid body (`rattlejax.check_body`) or `g <= 0`
    (concrete inputs only); `ValueError` for a batch of bodies (use `jax.vmap`).
    """
    _check_body_g(body, g)
    _check_single(body, "rest_eigenvalues")
    l2a, l2b, _ = lambda_squared(body, jnp.asarray(g, jnp.float64))
    # l2b = (tr - disc)/2 is the more negative root: the faster mode comes first.
    la, lb = jnp.sqrt(l2b + 0j), jnp.sqrt(l2a + 0j)
    z = jnp.zeros_like(la)
    return jnp.stack([z, la, -la, lb, -lb, z], -1)


@jax.jit
def spin_sensitivity(body: Rattleback, g, lam2):
    r"""$\partial\,\mathrm{Re}\,\lambda/\partial\omega_3$ at rest, for the mode with $\lambda^2$ = `lam2`.

    First-order perturbation of the eigenvalue $\lambda = \sqrt{\lambda^2}$ (upper root)
    under $J(\omega_3) = J_0 + \omega_3 J_1$, with $J_1$ from autodiff, on the 4x4
    oscillatory block $(\omega_1, \omega_2, u_1, u_2)$.
    """
    y0 = jnp.array([0.0, 0.0, 0.0, 0.0, 0.0, -1.0])
    model = Model(body, g=g)
    idx = jnp.array([0, 1, 3, 4])

    def J_of(w3):
        J = jacobian(model, y0.at[2].set(w3))
        return J[idx][:, idx]

    J0 = J_of(0.0)
    J1 = jax.jacfwd(J_of)(0.0)

    def one(l2):
        lam = jnp.sqrt(l2 + 0j)
        # Jacobi's formula: d/dw3 det(J - lam E) = 0 gives
        # dlam/dw3 = tr(adj(B) J1) / tr(adj(B)), B = J0 - lam E (adj(B) is rank one, r l^T).
        adj = _adjugate4(J0 - lam * jnp.eye(4))
        return jnp.real(jnp.trace(adj @ J1) / jnp.trace(adj))

    # `lam2` may hold several roots (one Jacobian serves them all).
    return jax.vmap(one)(jnp.atleast_1d(lam2)).reshape(jnp.shape(lam2))


def _det3(M):
    """Determinant of a 3x3 matrix by cofactors (no LAPACK call, so the program of
    `mode_frequencies` can be kept in the compile cache)."""
    return (
        M[0, 0] * (M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1])
        - M[0, 1] * (M[1, 0] * M[2, 2] - M[1, 2] * M[2, 0])
        + M[0, 2] * (M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0])
    )


def _adjugate4(B):
    """Adjugate of a 4x4 matrix from its 3x3 minors (differentiable, no inverse)."""
    idx = [[k for k in range(4) if k != i] for i in range(4)]
    cof = jnp.stack(
        [
            jnp.stack([((-1) ** (i + j)) * _det3(B[jnp.array(idx[i])][:, jnp.array(idx[j])]) for j in range(4)])
            for i in range(4)
        ]
    )
    return cof.T


def mode_frequencies(
    body: Rattleback, g: float = G, *, method: str = "closed_form"
) -> tuple[Float[Array, ""], Float[Array, ""]]:
    r"""Frequencies (Hz) of the coupled and uncoupled modes at upright rest.

    The frequencies come from the closed form (paper eq. eigenequation, corrected).
    The **coupled** mode is the one whose growth rate depends strongly on spin (paper
    section 4.3): the one with the larger $|\partial\,\mathrm{Re}\,\lambda/\partial\omega_3|$
    at zero spin, from first-order perturbation theory on the autodiff Jacobian. For
    the presets it is the faster (pitch) mode.

    Differentiable with respect to the body's leaves and vmappable over a batch of
    bodies (`jax.vmap(mode_frequencies)(bodies)`).

    **Arguments:**

    - `body`: a `Rattleback` (single, unbatched: a batch raises `ValueError`).
    - `g`: gravitational acceleration in m/s^2.
    - `method`: `"closed_form"` (default, paper eq. eigenequation) or `"autodiff"`
        (eigenvalues of the `jax.jacfwd` Jacobian, via `modes`; CPU only, as
        `jnp.linalg.eig`).

    **Returns:**

    `(f_coupled, f_uncoupled)` in Hz; NaN for a mode that is not oscillatory (unstable
    upright rest).

    **Raises:**

    - `ValueError` for an unknown `method`.
    - `TypeError` / `ValueError` for an invalid body (`rattlejax.check_body`: negative
        mass or semi-axes, moments violating the triangle inequalities, a centre of mass
        outside the body, wrong shapes) or `g <= 0`. Checked on concrete inputs only:
        under `jit`/`vmap`/`grad` nothing is checked and the function stays traceable.
    """
    if method not in ("closed_form", "autodiff"):
        raise ValueError(f"method must be 'closed_form' or 'autodiff', got {method!r}")
    _check_body_g(body, g)
    _check_single(body, "mode_frequencies")
    if method == "autodiff":
        m = modes(body, 0.0, g=g)
        return m.freq_coupled_hz, m.freq_uncoupled_hz
    g = jnp.asarray(g, jnp.float64)  # pyright: ignore[reportAssignmentType]
    l2a, l2b, _ = lambda_squared(body, g)
    fa = jnp.sqrt(-jnp.real(l2a)) / (2 * jnp.pi)
    fb = jnp.sqrt(-jnp.real(l2b)) / (2 * jnp.pi)
    # The label is a discrete choice: no gradient flows through the sensitivities. l2b is
    # the more negative root: b is the fast mode.
    sens = spin_sensitivity(jax.lax.stop_gradient(body), g, jax.lax.stop_gradient(jnp.stack([l2a, l2b])))
    fast = coupled_is_fast(sens[1], sens[0])
    f_c, f_u = jnp.where(fast, fb, fa), jnp.where(fast, fa, fb)
    # unstable upright rest (a root lambda^2 > 0): no resonance, the coupled mode is undefined
    return jnp.where(jnp.isnan(fa) | jnp.isnan(fb), jnp.nan, f_c), f_u


def predicted_resonance_hz(body: Rattleback, g: float = G) -> Float[Array, ""]:
    """Predicted spin-resonance base frequency $2 f_{coupled}$ in Hz (paper eq. resonant).

    NaN when the coupled mode is not oscillatory (unstable upright rest).

    **Raises:**

    As `mode_frequencies`: `TypeError` / `ValueError` for an invalid body or `g <= 0`
    (concrete inputs only).
    """
    return 2.0 * mode_frequencies(body, g)[0]


class Modes(eqx.Module):
    r"""Eigen-analysis of the linearised rattleback about one state (result of `modes`).

    The two oscillatory modes are the eigenvalue pairs with the largest positive
    imaginary parts. Following the paper (section 4.3), the **coupled** mode is the one
    whose growth rate is strongly tied to spin: the one with the larger
    $|\partial\,\mathrm{Re}\,\lambda/\partial n|$, the first-order sensitivity of its real
    part to the spin rate $n$ at the linearisation state (left/right eigenvector
    perturbation, $\partial\lambda = l^T J_n r / l^T r$ with $J_n = \partial J/\partial n$).
    On a tie (for instance $\delta = 0$ or $I_{12} = 0$, where both sensitivities vanish)
    the faster mode is called coupled, the limit $\delta \to 0$ (`coupled_is_fast`, the
    rule `mode_frequencies` shares). Where upright rest is unstable (a mode is not
    oscillatory) the coupled frequency is NaN: there is no resonance.

    **Fields:**

    - `eigenvalues`: the six eigenvalues (1/s, complex), ordered
        $(\lambda_c, \bar\lambda_c, \lambda_u, \bar\lambda_u, \mu_1, \mu_2)$: coupled
        pair, uncoupled pair, then the two remaining ones (zero about upright rest and
        steady spin).
    - `eigenvectors`: right eigenvectors as columns, in the same order, shape (6, 6).
    - `freq_coupled_hz`, `freq_uncoupled_hz`: $\mathrm{Im}\,\lambda/2\pi$ in Hz (NaN for a
        mode that is not oscillatory, e.g. an unstable upright body).
    - `growth_coupled`, `growth_uncoupled`: $\mathrm{Re}\,\lambda$ in 1/s (positive grows).
    - `sensitivity_coupled`, `sensitivity_uncoupled`: $\partial\,\mathrm{Re}\,\lambda/\partial n$
        in (1/s) per (rad/s), dimensionless.
    - `coupled_is_fast`: boolean, whether the coupled mode is the faster one.
    - `spin`: spin rate $n = -\omega\cdot\hat u$ of the linearisation state (rad/s).
    - `jacobian`: the 6x6 Jacobian it came from.
    """

    eigenvalues: Complex[Array, 6]
    eigenvectors: Complex[Array, "6 6"]
    freq_coupled_hz: Float[Array, ""]
    freq_uncoupled_hz: Float[Array, ""]
    growth_coupled: Float[Array, ""]
    growth_uncoupled: Float[Array, ""]
    sensitivity_coupled: Float[Array, ""]
    sensitivity_uncoupled: Float[Array, ""]
    coupled_is_fast: Bool[Array, ""]
    spin: Float[Array, ""]
    jacobian: Float[Array, "6 6"]

    @property
    def predicted_resonance_hz(self) -> Float[Array, ""]:
        """$2 f_{coupled}$ in Hz (paper eq. resonant)."""
        return 2.0 * self.freq_coupled_hz


def upright_spin_state(spin: Float[ArrayLike, ""] = 0.0) -> Float[Array, 6]:
    """The upright state spinning steadily at `spin` rad/s: $(0, 0, n, 0, 0, -1)$.

    Upright steady spin is an equilibrium of the conservative model for any `spin`.

    **Raises:**

    `ValueError` for a non-finite `spin` (concrete inputs only).
    """
    check_finite("spin", spin, "rad/s")
    n = jnp.asarray(spin, jnp.float64)
    return jnp.stack([0.0 * n, 0.0 * n, n, 0.0 * n, 0.0 * n, -1.0 + 0.0 * n])


def modes(
    model_or_body: Model | Rattleback,
    spin: Float[ArrayLike, ""] = 0.0,
    *,
    state: Float[ArrayLike, 6] | None = None,
    g: float = G,
    t: float = 0.0,
) -> Modes:
    r"""Eigenvalues, eigenvectors and the coupled/uncoupled modes about a state.

    By default the state is upright steady spin $(0, 0, n, 0, 0, -1)$ (paper section
    4.3 linearises about $n = \pm 0.5$ rad/s); pass `state` for any other state (then
    `spin` is ignored and the spin rate is $-\omega\cdot\hat u$ of the state). The Jacobian
    is the `jax.jacfwd` one of `vector_field`, so drag and a base excitation (at time
    `t`) are included when `model_or_body` is a `Model`.

    Single sample: `jax.vmap(modes)(bodies)` for a batch (vmap over `spin` works too).
    Uses `jnp.linalg.eig`, which JAX implements on CPU only. Eigenvalues, frequencies
    and growth rates are differentiable (for simple eigenvalues); eigenvectors and
    sensitivities are not (they carry `stop_gradient`).

    **Arguments:**

    - `model_or_body`: a `Model`, or a `Rattleback` (then a conservative model on a
        fixed platform with gravity `g`).
    - `spin`: spin rate $n$ in rad/s of the upright linearisation state.
    - `state`: optional state $(\omega, \hat u)$, shape (6,).
    - `g`: gravity in m/s^2, used only when a `Rattleback` is given.
    - `t`: time in s at which the excitation is evaluated.

    **Returns:**

    A `Modes`.

    **Raises:**

    - `TypeError` if `model_or_body` is neither a `Model` nor a `Rattleback`.
    - `TypeError` / `ValueError` for an invalid body or model (`rattlejax.check_body`,
        `rattlejax._validate.check_model`), a non-finite `spin` or `t`, `g <= 0`, or a
        `state` that is not shape (6,), finite and with a unit vertical. Checked on
        concrete inputs only (under `jit`/`vmap`/`grad` nothing is checked).
    """
    if isinstance(model_or_body, Rattleback):
        _check_body_g(model_or_body, g)
        model = Model(model_or_body, g=g)
    elif isinstance(model_or_body, Model):
        check_model(model_or_body, warn_unstable=False)
        model = model_or_body
    else:
        raise TypeError(f"model_or_body must be a Model or a Rattleback, got {type(model_or_body).__name__}")
    _check_single(model.body, "modes")
    check_scalar("spin", spin, "rad/s")
    check_scalar("t", t, "s")
    check_finite("t", t, "s")
    if state is None:
        y = upright_spin_state(spin)
    else:
        check_state(state, name="state")
        y = jnp.asarray(state, jnp.float64)
    return _modes_impl(model, y, jnp.asarray(t, jnp.float64))


@eqx.filter_jit
def _modes_impl(model, y, t):
    J, Jn = mode_jacobians(model, y, t)
    return modes_of_jacobians(J, Jn, y)


def mode_jacobians(model, y, t):
    """The Jacobian at `y` and its derivative with respect to the spin rate $n$ (no LAPACK
    call: this part can be compiled once and kept; `rattlejax modes` does, in `cli/_modes`)."""
    u = y[3:]
    n_dir = jnp.concatenate([-u / jnp.linalg.norm(u), jnp.zeros(3)])  # d omega for d n = 1

    def J_of(s):
        return jacobian(model, y + s * n_dir, t)

    return J_of(0.0), jax.jacfwd(J_of)(jnp.float64(0.0))


def modes_of_jacobians(J, Jn, y):
    """`Modes` from the Jacobian `J` at state `y` and its spin derivative `Jn`."""
    # Eigenvalues are differentiable; eigenvectors (and the sensitivities built from them)
    # are computed on stop_gradient(J): JAX has no eigenvector derivative for non-symmetric
    # matrices, and the repeated zero eigenvalues make it ill-defined anyway.
    lam = jnp.linalg.eigvals(J)
    _, V = jnp.linalg.eig(jax.lax.stop_gradient(J))
    mu, W = jnp.linalg.eig(jax.lax.stop_gradient(J).T)
    Jn = jax.lax.stop_gradient(Jn)
    # left eigenvector of each lam: the column of W whose eigenvalue is nearest.
    match = jnp.argmin(jnp.abs(lam[:, None] - mu[None, :]), axis=1)
    L = W[:, match]
    Jn_c = Jn.astype(lam.dtype)
    dlam = jnp.einsum("ik,ij,jk->k", L, Jn_c, V) / jnp.einsum("ik,ik->k", L, V)
    order = jnp.argsort(-jnp.imag(lam))  # decreasing imaginary part
    i_fast, i_slow = order[0], order[1]
    s_fast, s_slow = jnp.real(dlam[i_fast]), jnp.real(dlam[i_slow])
    fast = coupled_is_fast(s_fast, s_slow)
    i_c = jnp.where(fast, i_fast, i_slow)
    i_u = jnp.where(fast, i_slow, i_fast)

    # conjugate partners: the eigenvalue nearest conj(lam_i), other than lam_i itself.
    def partner(i):
        d = jnp.abs(lam - jnp.conj(lam[i]))
        d = jnp.where(jnp.arange(6) == i, jnp.inf, d)
        return jnp.argmin(d)

    i_cb, i_ub = partner(i_c), partner(i_u)
    first = jnp.stack([i_c, i_cb, i_u, i_ub])
    used = jnp.zeros(6, bool).at[first].set(True)
    rest = jnp.argsort(jnp.where(used, 1, 0), stable=True)[:2]
    perm = jnp.concatenate([first, rest])
    return Modes(
        eigenvalues=lam[perm],
        eigenvectors=V[:, perm],
        # not oscillatory (unstable upright rest): the coupled mode is undefined, as in `mode_frequencies`
        freq_coupled_hz=jnp.where(jnp.isnan(_osc_freq(lam, i_c) + _osc_freq(lam, i_u)), jnp.nan, _osc_freq(lam, i_c)),
        freq_uncoupled_hz=_osc_freq(lam, i_u),
        growth_coupled=jnp.real(lam[i_c]),
        growth_uncoupled=jnp.real(lam[i_u]),
        sensitivity_coupled=jnp.real(dlam[i_c]),
        sensitivity_uncoupled=jnp.real(dlam[i_u]),
        coupled_is_fast=fast,
        spin=-jnp.dot(y[:3], y[3:]),
        jacobian=J,
    )


def _osc_freq(lam, i):
    """Im(lam_i)/2pi in Hz, NaN when the mode is not oscillatory (as `mode_frequencies`)."""
    im = jnp.imag(lam[i])
    return jnp.where(im > 1e-9 * jnp.max(jnp.abs(lam)), im, jnp.nan) / (2 * jnp.pi)


def characteristic_eigenvalues(J: Float[Array, "6 6"]) -> Complex[Array, 4]:
    r"""The four roots of the biquadratic (paper eq. characteristic) built from any Jacobian
    of the structure of eq. jacobian: $\lambda^4 - (J_{u_1}^{(2)} - J_{u_2}^{(1)})\lambda^2
    + (J_{u_1}^{(1)} J_{u_2}^{(2)} - J_{u_2}^{(1)} J_{u_1}^{(2)}) = 0$, with the entries read
    from `J[0:2, 3:5]`.

    **Returns:**

    $(+\lambda_a, -\lambda_a, +\lambda_b, -\lambda_b)$, complex, shape (4,).

    **Raises:**

    `ValueError` if `J` is not shape (6, 6) or (concrete `J`) not finite.
    """
    check_trailing_shape("J", J, (6, 6), "(a Jacobian)", batched=False)
    check_finite("J", J)
    j11, j12, j21, j22 = J[0, 3], J[0, 4], J[1, 3], J[1, 4]
    tr = j21 - j12
    disc = jnp.sqrt(tr**2 - 4 * (j11 * j22 - j12 * j21) + 0j)
    la = jnp.sqrt(0.5 * (tr - disc))
    lb = jnp.sqrt(0.5 * (tr + disc))
    return jnp.stack([la, -la, lb, -lb])
