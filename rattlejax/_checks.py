"""Generic input checks, run eagerly on concrete values before anything is compiled.

Numbers, shapes, integers, flags, choices, states and times: every check here works on
plain values and needs no model class, so every module of the package (the model modules
included) may import it; it imports nothing from rattlejax. The checks of the model's
objects (`check_body`, `check_excitation`, `check_model`) are in `_validate`, on top of it.

Each check raises a `ValueError` (a value out of range) or a `TypeError` (not a number, a
wrong kind of object) whose message names the parameter, the offending value and the valid
range, in the form

    `name` must be <requirement>, got <value> (valid range <range>)

Leaves that are tracers (inside `jit`, `vmap` or `grad`) are skipped, so that the
functions that call these checks stay traceable: validation is for the boundary, not
for traced code. Shapes are static under tracing and are checked either way.

docs/errors.md lists every error a user can meet, with its cause and remedy.
"""

from __future__ import annotations

import numbers

import jax
import numpy as np
from jax.core import Tracer

# ----------------------------------------------------------------------------- helpers


def is_traced(*trees) -> bool:
    """Whether any leaf of `trees` is a JAX tracer (the call runs under `jit`/`vmap`/`grad`)."""
    return any(isinstance(leaf, Tracer) for leaf in jax.tree_util.tree_leaves(trees))


def values_repr(self) -> str:
    """The `__repr__` of a physics object: its fields with their values (equinox's
    pretty-printer with `short_arrays=False`); under `jit`/`vmap`/`grad` the shapes."""
    import equinox as eqx

    return eqx.tree_pformat(self, short_arrays=is_traced(self))


def _unit(unit: str) -> str:
    return f" {unit}" if unit else ""


def _in(unit: str) -> str:
    return f" in {unit}" if unit else ""


def _fmt(v) -> str:
    """A value as it appears after "got" in a message."""
    if isinstance(v, np.ndarray):
        if v.ndim == 0:
            v = v.item()
        elif v.size <= 6:
            return repr(v.tolist())
        else:
            return f"an array of shape {v.shape}"
    if isinstance(v, float):
        return repr(v)
    return repr(v)


def where_index(mask) -> str:
    """Describe where the first failing element of an array check is (its index)."""
    mask = np.asarray(mask)
    if mask.ndim == 0:
        return ""
    idx = np.argwhere(mask)[0]
    return f" (at index {tuple(int(i) for i in idx)})"


def first_where(x, mask):
    """The first element of `x` where `mask` holds, as a Python float."""
    return float(np.broadcast_to(x, mask.shape)[mask].ravel()[0])


def numeric_leaves(tree):
    """The leaves of `tree` that hold real numbers (arrays of a numeric dtype or Python numbers, not bools)."""
    out = []
    for leaf in jax.tree_util.tree_leaves(tree):
        if isinstance(leaf, (bool, np.bool_)):
            continue
        dtype = getattr(leaf, "dtype", None)
        if dtype is not None:
            if np.issubdtype(dtype, np.integer) or np.issubdtype(dtype, np.floating):
                out.append(leaf)
        elif isinstance(leaf, numbers.Real):
            out.append(leaf)
    return out


def _describe_type(x) -> str:
    return f"{x!r} ({type(x).__name__})"


def as_real(name: str, x, unit: str = ""):
    """A concrete float64 numpy copy of `x`, or `None` when `x` holds a tracer.

    **Raises:**

    `TypeError` if `x` is not a real number or an array of real numbers: strings
    (`t1='1'`), booleans, complex numbers, `None` and other objects are refused rather
    than converted.
    """
    if is_traced(x):
        return None
    if isinstance(x, (str, bytes, bool, np.bool_)) or x is None:
        raise TypeError(f"{name} must be a real number{_in(unit)}, got {_describe_type(x)}")
    try:
        a = np.asarray(x)
    except Exception:  # ragged lists, objects numpy cannot read
        raise TypeError(f"{name} must be a real number or an array of real numbers{_in(unit)}, got {x!r}") from None
    if a.dtype.kind not in "iuf":
        kind = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "bytes", "O": "objects"}.get(
            a.dtype.kind, str(a.dtype)
        )
        raise TypeError(f"{name} must be a real number or an array of real numbers{_in(unit)}, got {kind}: {_fmt(a)}")
    return a.astype(np.float64)


def to_float64(name: str, x, unit: str = ""):
    """`x` as a float64 JAX array, after `as_real`'s type check (tracers pass through)."""
    import jax.numpy as jnp

    a = as_real(name, x, unit)
    if a is None or isinstance(x, jax.Array):
        return jnp.asarray(x, dtype=jnp.float64)
    return jax.device_put(a)  # a copy to the device, not a conversion program compiled at start-up


def check_trailing_shape(name: str, x, trailing: tuple, what: str = "", *, batched: bool = True):
    """`x` must have shape `trailing`, or `(..., *trailing)` when `batched`.

    Works on tracers too (shapes are static).

    **Raises:**

    `ValueError` naming the expected and the actual shape.
    """
    shape = tuple(np.shape(x))
    n = len(trailing)
    if batched:
        ok = len(shape) >= n and shape[len(shape) - n :] == tuple(trailing)
    else:
        ok = shape == tuple(trailing)
    if not ok:
        batch = f", or (..., {', '.join(map(str, trailing))}) for a batch" if batched else ""
        raise ValueError(
            f"{name} must have shape {tuple(trailing)}{' ' + what if what else ''}{batch}, got shape {shape}"
        )


def check_scalar(name: str, x, unit: str = ""):
    """`x` must be a single real number (a 0-d array is fine)."""
    a = as_real(name, x, unit)
    shape = np.shape(x) if a is None else a.shape
    if shape != ():
        raise ValueError(f"{name} must be a single number{_in(unit)}, got an array of shape {tuple(shape)}")


def check_finite(name: str, x, unit: str = ""):
    """Every element of `x` must be finite (not NaN or +-inf)."""
    a = as_real(name, x, unit)
    if a is None:
        return
    bad = ~np.isfinite(a)
    if bad.any():
        raise ValueError(f"{name} must be finite, got {first_where(a, bad)!r}{_unit(unit)}{where_index(bad)}")


def check_positive(name: str, x, unit: str = ""):
    """Every element of `x` must be finite and > 0."""
    a = as_real(name, x, unit)
    if a is None:
        return
    bad = ~(np.isfinite(a) & (a > 0))
    if bad.any():
        raise ValueError(
            f"{name} must be finite and > 0{_unit(unit)}, got {first_where(a, bad)!r}{_unit(unit)}{where_index(bad)} "
            f"(valid range: (0, inf){_unit(unit)})"
        )


def check_nonnegative(name: str, x, unit: str = ""):
    """Every element of `x` must be finite and >= 0."""
    a = as_real(name, x, unit)
    if a is None:
        return
    bad = ~(np.isfinite(a) & (a >= 0))
    if bad.any():
        raise ValueError(
            f"{name} must be finite and >= 0{_unit(unit)}, got {first_where(a, bad)!r}{_unit(unit)}{where_index(bad)} "
            f"(valid range: [0, inf){_unit(unit)})"
        )


def check_in_range(name: str, x, lo: float, hi: float, unit: str = "", *, closed: tuple[bool, bool] = (True, True)):
    """Every element of `x` must be finite and lie in the interval from `lo` to `hi` (`closed` ends)."""
    a = as_real(name, x, unit)
    if a is None:
        return
    check_finite(name, a, unit)
    ok = (a >= lo if closed[0] else a > lo) & (a <= hi if closed[1] else a < hi)
    bad = ~ok
    if bad.any():
        interval = f"{'[' if closed[0] else '('}{lo!r}, {hi!r}{']' if closed[1] else ')'}"
        raise ValueError(
            f"{name} must lie in {interval}{_unit(unit)}, got {first_where(a, bad)!r}{_unit(unit)}{where_index(bad)}"
        )


def check_int(name: str, x, minimum: int | None = None):
    """`x` must be a Python or numpy integer (not a bool), `>= minimum` when given.

    **Raises:**

    `TypeError` for a non-integer, `ValueError` below `minimum`.
    """
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (numbers.Integral, np.integer)):
        raise TypeError(f"{name} must be an int, got {_describe_type(x)}")
    if minimum is not None and x < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {int(x)!r}")


def check_bool(name: str, x):
    """`x` must be a bool (a flag: `periodic=`, `remove_mean=`, ...)."""
    if not isinstance(x, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {_describe_type(x)}")


def check_choice(name: str, x, choices):
    """`x` must be one of `choices`."""
    try:
        ok = x in choices
    except TypeError:  # unhashable
        ok = False
    if not ok:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}, got {x!r}")


def check_state(y0, *, batched: bool = False, name: str = "y0", tol: float = 1e-6):
    r"""Validate a state $(\omega_1, \omega_2, \omega_3, u_1, u_2, u_3)$: shape, finite, $|u| = 1$.

    **Arguments:**

    - `y0`: the state.
    - `batched`: accept a batch of states, shape (..., 6) (default: exactly one, (6,)).
    - `name`: the parameter's name in messages.
    - `tol`: allowed deviation of $|u|$ from 1.

    **Raises:**

    `TypeError` for non-numbers; `ValueError` for a wrong shape, a non-finite entry or
    a vertical $u$ that is not a unit vector.
    """
    y = as_real(name, y0)
    shape = tuple(np.shape(y0)) if y is None else y.shape
    if batched:
        ok = len(shape) >= 1 and shape[-1] == 6
    else:
        ok = shape == (6,)
    if not ok:
        hint = (
            ""
            if batched
            else ("; one state per call (use jax.vmap or rattlejax.sweep for a batch)" if shape[-1:] == (6,) else "")
        )
        raise ValueError(
            f"{name} must have shape {'(..., 6)' if batched else '(6,)'} (w1, w2, w3 in rad/s, then the unit "
            f"vertical u1, u2, u3), got shape {shape}{hint}"
        )
    if y is None:
        return
    check_finite(name, y)
    norm = np.linalg.norm(y[..., 3:], axis=-1)
    bad = np.abs(norm - 1.0) > tol
    if bad.any():
        raise ValueError(
            f"{name}[3:6] (the vertical u) must be a unit vector, got |u| = {first_where(norm, bad)!r}{where_index(bad)} "
            f"(valid: |u| = 1 within {tol:g}; rattlejax.upright_state builds one)"
        )


def check_times(t0, t1):
    """`t0` and `t1` must be finite numbers (s) with `t1 > t0`."""
    for name, t in (("t0", t0), ("t1", t1)):
        check_scalar(name, t, "s")
        check_finite(name, t, "s")
    a, b = as_real("t0", t0), as_real("t1", t1)
    if a is not None and b is not None and not b > a:
        raise ValueError(
            f"t1 must be > t0, got t0={float(a)!r} s, t1={float(b)!r} s (valid range: t1 > {float(a)!r} s)"
        )


def check_save_times(ts, t0, t1, *, name: str = "ts"):
    """Save times: a non-empty 1-D array of finite, non-decreasing times (s) inside [t0, t1]."""
    a = as_real(name, ts, "s")
    if a is None:
        return
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array of times in s, got shape {a.shape}")
    check_finite(name, a, "s")
    d = np.diff(a)
    if np.any(d < 0):
        j = int(np.argmax(d < 0))
        raise ValueError(
            f"{name} must be non-decreasing, got {name}[{j}] = {float(a[j])!r} s followed by "
            f"{name}[{j + 1}] = {float(a[j + 1])!r} s"
        )
    lo, hi = as_real("t0", t0, "s"), as_real("t1", t1, "s")
    if lo is not None and hi is not None and (a[0] < lo or a[-1] > hi):
        v = float(a[0] if a[0] < lo else a[-1])
        raise ValueError(f"{name} must lie inside [t0, t1] = [{float(lo)!r}, {float(hi)!r}] s, got {v!r} s")


def check_window(t1, t_avg):
    """A run of `t1` s averaged over its last `t_avg` s: scalars with `0 < t_avg <= t1`."""
    t1n, tan = np.asarray(t1, dtype=np.float64), np.asarray(t_avg, dtype=np.float64)
    if t1n.ndim or tan.ndim:
        raise ValueError("t1 and t_avg must be scalars (s)")
    if not (np.isfinite(t1n) and t1n > 0):
        raise ValueError(f"t1 must be > 0 s, got {t1!r}")
    if not (np.isfinite(tan) and 0 < tan <= t1n):
        raise ValueError(f"t_avg must satisfy 0 < t_avg <= t1 = {float(t1n)} s, got {t_avg!r}")


def check_read_times(t_read, *, name: str = "t_read") -> np.ndarray:
    """Read-out times: one time or a non-decreasing 1-D array of finite times > 0 s (the save
    times of `check_save_times` after t = 0). Returns them as a 1-D float64 array."""
    t = as_real(name, t_read, "s")
    assert t is not None
    t = np.atleast_1d(t)
    check_save_times(t, 0.0, np.inf, name=name)
    if not t[0] > 0:
        raise ValueError(f"{name} must be read-out time(s) > 0 s, got {float(t[0])!r} s")
    return t


def check_below_g(what: str, accel, g, where: str = "") -> None:
    """The platform's acceleration (`what`: the parameter, e.g. "accel_amplitude" or
    "base.peak_accel()"; m/s^2, any shape) must stay below `g`: the rolling model assumes the
    body stays on the platform.
    `where` says where the first offending value is (e.g. " at 25 Hz").

    **Raises:**

    `ValueError` naming the value, g and why.
    """
    a = np.abs(np.asarray(accel, np.float64))
    gv = float(np.min(np.asarray(g, np.float64)))
    bad = ~(a < gv)
    if bad.any():
        raise ValueError(
            f"{what} must be below g = {gv:.4g} m/s^2, otherwise the body leaves the platform (the rolling model "
            f"assumes contact); got {float(a[bad].ravel()[0])!r} m/s^2{where}; above g, use "
            "rattlejax.CoulombContact (slip, flight and impacts)"
        )
