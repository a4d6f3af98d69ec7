"""Input checks, run eagerly on concrete values before anything is compiled.

Every check names the parameter, the offending value and the valid range. Leaves that
are tracers (inside `jit`, `vmap` or `grad`) are skipped: validation is for the
boundary, not for traced code.
"""

from __future__ import annotations

import warnings

import jax
import numpy as np


class UnstableUprightWarning(UserWarning):
    """The upright rest state of the given body is unstable."""


def _concrete(x):
    if isinstance(x, jax.core.Tracer):
        return None
    return np.asarray(x, dtype=np.float64)


def _where(mask):
    """Describe the first failing lane of a (possibly batched) check."""
    if mask.ndim == 0:
        return ""
    idx = np.argwhere(mask)[0]
    return f" (batch index {tuple(int(i) for i in idx)})"


def check_finite(name, x):
    x = _concrete(x)
    if x is None:
        return
    bad = ~np.isfinite(x)
    if bad.any():
        raise ValueError(f"{name} must be finite, got {float(x[bad].ravel()[0])!r}{_where(bad)}")


def check_positive(name, x, unit=""):
    x = _concrete(x)
    if x is None:
        return
    check_finite(name, x)
    bad = ~(x > 0)
    if bad.any():
        raise ValueError(
            f"{name} must be > 0 {unit}".rstrip() + f", got {float(x[bad].ravel()[0])!r}{_where(bad)}"
        )


def check_nonnegative(name, x, unit=""):
    x = _concrete(x)
    if x is None:
        return
    check_finite(name, x)
    bad = ~(x >= 0)
    if bad.any():
        raise ValueError(
            f"{name} must be >= 0 {unit}".rstrip() + f", got {float(x[bad].ravel()[0])!r}{_where(bad)}"
        )


def check_body(body, *, warn_unstable: bool = True):
    """Validate a (possibly batched) `Rattleback`.

    **Raises:**

    `ValueError` naming the parameter: non-positive mass or semi-axes, non-positive
    principal moments, moments violating the triangle inequalities, non-finite delta or
    com_offset, a centre of mass at or beyond the surface.

    **Warns:**

    `UnstableUprightWarning` when a radius of curvature at the upright contact point,
    $a_1^2/a_3$ or $a_2^2/a_3$, is below the centre-of-mass height $a_3 - h$.
    """
    check_positive("mass", body.mass, "kg")
    check_positive("semi_axes", body.semi_axes, "m")
    check_positive("principal_inertia", body.principal_inertia, "kg m^2")
    check_finite("delta", body.delta)
    check_finite("com_offset", body.com_offset)
    J = _concrete(body.principal_inertia)
    if J is not None:
        tol = 1e-12 * np.max(J, axis=-1, keepdims=True)
        for i, (j, k) in enumerate(((1, 2), (0, 2), (0, 1))):
            bad = J[..., i] > J[..., j] + J[..., k] + tol[..., 0]
            if bad.any():
                raise ValueError(
                    "principal_inertia must satisfy the triangle inequalities "
                    f"I{i+1}{i+1} <= I{j+1}{j+1} + I{k+1}{k+1}; got {J[bad][0].tolist()!r}{_where(bad)}"
                )
    a = _concrete(body.semi_axes)
    h = _concrete(body.com_offset)
    if a is not None and h is not None:
        height = a[..., 2] - h
        bad = ~(np.abs(h) < a[..., 2])
        if bad.any():
            raise ValueError(
                f"com_offset must lie inside the body, |h| < a3; got h={float(np.broadcast_to(h, bad.shape)[bad][0])!r}"
                f" with a3={float(a[..., 2][bad][0])!r} m{_where(bad)}"
            )
        if warn_unstable:
            rho = np.minimum(a[..., 0] ** 2, a[..., 1] ** 2) / a[..., 2]
            unstable = rho < height
            if unstable.any():
                warnings.warn(
                    "upright rest is unstable: a radius of curvature at the contact point "
                    f"(min(a1^2, a2^2)/a3 = {rho[unstable].ravel()[0]:.4g} m) is below the centre-of-mass "
                    f"height a3 - h = {np.broadcast_to(height, unstable.shape)[unstable].ravel()[0]:.4g} m"
                    f"{_where(unstable)}",
                    UnstableUprightWarning,
                    stacklevel=3,
                )


def check_state(y0, *, tol: float = 1e-6):
    """Validate an initial state `(w1, w2, w3, u1, u2, u3)`: shape (..., 6), finite, |u| = 1."""
    y = _concrete(y0)
    if y is None:
        return
    if y.shape[-1:] != (6,):
        raise ValueError(f"y0 must have shape (6,) (w1, w2, w3, u1, u2, u3), got shape {y.shape}")
    check_finite("y0", y)
    norm = np.linalg.norm(y[..., 3:], axis=-1)
    bad = np.abs(norm - 1.0) > tol
    if bad.any():
        raise ValueError(
            f"y0[3:6] (the vertical u) must be a unit vector, |u| = 1 within {tol:g}; "
            f"got |u| = {float(norm[bad].ravel()[0])!r}{_where(bad)}"
        )


def check_model(model, *, warn_unstable: bool = True):
    """Validate a `Model`: its body, g > 0, and a platform acceleration below g."""
    check_body(model.body, warn_unstable=warn_unstable)
    check_positive("g", model.g, "m/s^2")
    if model.base is not None:
        peak = _concrete(model.base.peak_accel())
        g = _concrete(model.g)
        if peak is not None and g is not None:
            bad = ~(peak < g)
            if bad.any():
                raise ValueError(
                    "base acceleration amplitude must be below g "
                    f"({float(np.min(g)):.4g} m/s^2), otherwise the body leaves the platform; got "
                    f"{float(np.broadcast_to(peak, bad.shape)[bad].ravel()[0])!r} m/s^2{_where(bad)}"
                )
    if model.drag is not None:
        for leaf in jax.tree_util.tree_leaves(model.drag):
            check_nonnegative("drag coefficients", leaf)


def check_times(t0, t1):
    for name, t in (("t0", t0), ("t1", t1)):
        check_finite(name, t)
    a, b = _concrete(t0), _concrete(t1)
    if a is not None and b is not None and not np.all(b > a):
        raise ValueError(f"t1 must be > t0, got t0={float(np.min(a))!r} s, t1={float(np.min(b))!r} s")
