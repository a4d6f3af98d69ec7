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

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._body import Rattleback
from ._dynamics import Model, vector_field


def jacobian(model: Model, y: Float[Array, "6"], t: float = 0.0) -> Float[Array, "6 6"]:
    """The 6x6 Jacobian $\\partial F/\\partial y$ of `vector_field` at state `y`, by `jax.jacfwd`.

    **Arguments:**

    - `model`: a `Model` (its excitation is evaluated at time `t`).
    - `y`: state, shape (6,).
    - `t`: time in s (default 0).

    **Returns:**

    Shape (6, 6).
    """
    return jax.jacfwd(vector_field, argnums=1)(jnp.asarray(t, jnp.float64), jnp.asarray(y), model)


def _restoring_block(body: Rattleback, g):
    """Return $J_u$, the 2x2 block $\\partial(\\dot\\omega_1, \\dot\\omega_2)/\\partial(u_1, u_2)$."""
    a1, a2, a3 = (body.semi_axes[..., i] for i in range(3))
    c = a3 - body.com_offset
    M = body.mass
    I = body.inertia_matrix
    i1, i2, i12 = I[..., 0, 0], I[..., 1, 1], I[..., 0, 1]
    alpha = a2**2 / a3 - c  # roll: radius of curvature minus centre-of-mass height
    beta = c - a1**2 / a3  # pitch: minus the same for the b1 direction
    p1 = i1 + M * c**2
    p2 = i2 + M * c**2
    det2 = p1 * p2 - i12**2
    s = M * g / det2
    return s * jnp.stack(
        [jnp.stack([-i12 * beta, p2 * alpha], -1), jnp.stack([p1 * beta, -i12 * alpha], -1)], -2
    )


def jacobian_analytic(body: Rattleback, g: float = 9.81) -> Float[Array, "6 6"]:
    r"""Closed-form Jacobian at upright rest $y_0 = (0, 0, 0, 0, 0, -1)$ (paper eq. jacobian).

    Conservative model on a fixed platform; entries $J_{u_i}^{(j)}$ from the corrected
    eq. Ju12, extended to the centre-of-mass offset $h$ (module docstring).

    **Arguments:**

    - `body`: a `Rattleback`.
    - `g`: gravitational acceleration in m/s^2.

    **Returns:**

    Shape (6, 6).
    """
    Ju = _restoring_block(body, jnp.asarray(g, jnp.float64))
    J = jnp.zeros((6, 6), dtype=jnp.float64)
    J = J.at[0:2, 3:5].set(Ju)
    J = J.at[3, 1].set(1.0)
    J = J.at[4, 0].set(-1.0)
    return J


def _lambda_squared(body: Rattleback, g):
    """The two roots $\\lambda^2$ of the biquadratic (paper eq. characteristic)."""
    Ju = _restoring_block(body, g)
    j11, j12, j21, j22 = Ju[..., 0, 0], Ju[..., 0, 1], Ju[..., 1, 0], Ju[..., 1, 1]
    tr = j21 - j12
    det = j11 * j22 - j12 * j21
    disc = jnp.sqrt((j21 + j12) ** 2 - 4 * j11 * j22 + 0j)
    return 0.5 * (tr + disc), 0.5 * (tr - disc), det


def rest_eigenvalues(body: Rattleback, g: float = 9.81) -> Float[Array, "6"]:
    """The six eigenvalues at upright rest from the closed form (paper eq. eigenequation).

    Ordered $(0, +\\lambda_a, -\\lambda_a, +\\lambda_b, -\\lambda_b, 0)$ with $|\\lambda_a| \\ge |\\lambda_b|$;
    purely imaginary for a stable upright body. Complex, shape (6,).
    """
    l2a, l2b, _ = _lambda_squared(body, jnp.asarray(g, jnp.float64))
    # l2b = (tr - disc)/2 is the more negative root: the faster mode comes first.
    la, lb = jnp.sqrt(l2b + 0j), jnp.sqrt(l2a + 0j)
    z = jnp.zeros_like(la)
    return jnp.stack([z, la, -la, lb, -lb, z], -1)


def _spin_sensitivity(body: Rattleback, g, lam2):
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
    lam = jnp.sqrt(lam2 + 0j)
    # Jacobi's formula: d/dw3 det(J - lam E) = 0 gives
    # dlam/dw3 = tr(adj(B) J1) / tr(adj(B)), B = J0 - lam E (adj(B) is rank one, r l^T).
    adj = _adjugate4(J0 - lam * jnp.eye(4))
    return jnp.real(jnp.trace(adj @ J1) / jnp.trace(adj))


def _adjugate4(B):
    """Adjugate of a 4x4 matrix from its 3x3 minors (differentiable, no inverse)."""
    idx = [[k for k in range(4) if k != i] for i in range(4)]
    cof = jnp.stack(
        [
            jnp.stack(
                [((-1) ** (i + j)) * jnp.linalg.det(B[jnp.array(idx[i])][:, jnp.array(idx[j])]) for j in range(4)]
            )
            for i in range(4)
        ]
    )
    return cof.T


def mode_frequencies(body: Rattleback, g: float = 9.81) -> tuple[Float[Array, ""], Float[Array, ""]]:
    r"""Frequencies (Hz) of the coupled and uncoupled modes at upright rest.

    The frequencies come from the closed form (paper eq. eigenequation, corrected).
    The **coupled** mode is the one whose growth rate depends strongly on spin (paper
    section 4.3): the one with the larger $|\partial\,\mathrm{Re}\,\lambda/\partial\omega_3|$
    at zero spin, from first-order perturbation theory on the autodiff Jacobian. For
    the presets it is the faster (pitch) mode.

    Differentiable with respect to the body's leaves and vmappable over a batch of
    bodies (`jax.vmap(mode_frequencies)(bodies)`).

    **Arguments:**

    - `body`: a `Rattleback` (single, unbatched).
    - `g`: gravitational acceleration in m/s^2.

    **Returns:**

    `(f_coupled, f_uncoupled)` in Hz; NaN for a mode that is not oscillatory (unstable
    upright rest).
    """
    g = jnp.asarray(g, jnp.float64)
    l2a, l2b, _ = _lambda_squared(body, g)
    fa = jnp.sqrt(-jnp.real(l2a)) / (2 * jnp.pi)
    fb = jnp.sqrt(-jnp.real(l2b)) / (2 * jnp.pi)
    sa = jnp.abs(_spin_sensitivity(body, g, l2a))
    sb = jnp.abs(_spin_sensitivity(body, g, l2b))
    a_coupled = sa >= sb
    return jnp.where(a_coupled, fa, fb), jnp.where(a_coupled, fb, fa)


def predicted_resonance_hz(body: Rattleback, g: float = 9.81) -> Float[Array, ""]:
    """Predicted spin-resonance base frequency $2 f_{coupled}$ in Hz (paper eq. resonant)."""
    return 2.0 * mode_frequencies(body, g)[0]
