r"""Identification from measured motion: what a real rattleback is, from a gyro record.

`identify_motion` fits body parameters, dissipation coefficients, the initial state and
sensor nuisances (a constant gyro bias, a timing offset between the record and the
platform) to a record of the body's motion, by weighted least squares

$$\min_p \sum_{v}\sum_i \Big(\frac{m_v(t_i; p) - d_{v,i}}{\sigma_v}\Big)^2,$$

with $\sigma_v$ the stated noise of variable $v$. The fit is by **multiple shooting**: the
record is cut into segments, each integrated from its own initial state (vmapped, one
adaptive Dopri8 solve per segment), and continuity at the segment ends is a heavily
weighted residual. A single shooting over a spin reversal is ill-conditioned (small
changes of the initial state move the reversal time); the segments keep every
trajectory near the data while the parameters move.

The 95 % intervals come from the curvature of the objective at the optimum (the
Gauss-Newton approximation of the Fisher information). The continuity conditions are
eliminated exactly: the sensitivities of the segments are chained, so the Jacobian is
that of a single shooting from the fitted initial state, $J$, and the covariance is
$(J^T J)^{-1}$ (residuals already divided by the noise). Positive parameters are fitted
in $\log$, so their intervals are $\exp(\log p \pm 1.96\,\sigma_{\log p})$.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import sys
import time as _time
import typing
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ._body import Rattleback
from ._checks import check_choice, check_int, check_positive, check_state
from ._constants import G
from ._dissipation import AbstractDissipation
from ._dynamics import Model
from ._excitation import AbstractExcitation
from ._identify import _UNITS as _BODY_UNITS
from ._identify import INERTIA_MODELS, _model_parameters, body_from_parameters
from ._integrate import Adaptive, LaneStatus, default_dtmax, integrate
from ._motion_record import MOTION_UNITS, MOTION_VARIABLES, read_motion_record
from ._validate import check_body, check_excitation

if typing.TYPE_CHECKING:
    import xarray as xr

#: Names of the nuisance parameters.
NUISANCES = ("gyro_bias_w1", "gyro_bias_w2", "gyro_bias_w3", "time_offset")
#: Names of the initial-state parameters (u3 follows from |u| = 1, on the lower side).
STATE_NAMES = ("y0_w1", "y0_w2", "y0_w3", "y0_u1", "y0_u2")

_BODY_POSITIVE = ("mass", "a1", "a2", "a3", "I11", "I22", "I33")
_GROUPS = {
    "inertia": ("I11", "I22", "I33"),
    "axes": ("a1", "a2", "a3"),
    "gyro_bias": NUISANCES[:3],
    "y0": STATE_NAMES,
}
_UNITS = {
    **_BODY_UNITS,
    "gyro_bias_w1": "rad/s",
    "gyro_bias_w2": "rad/s",
    "gyro_bias_w3": "rad/s",
    "time_offset": "s",
    "y0_w1": "rad/s",
    "y0_w2": "rad/s",
    "y0_w3": "rad/s",
    "y0_u1": "1",
    "y0_u2": "1",
}
#: Relative 95 % half-width above which a parameter (or a combination) counts as not
#: pinned down by the record.
UNIDENTIFIABLE_HALF_WIDTH = 0.5
_Z95 = 1.959963984540054
#: The final weight of the continuity conditions: mismatches at segment ends count as
#: residuals divided by this fraction of the noise.
CONTINUITY = 1e-4


# ---------------------------------------------------------------------------------
# the dissipation's coefficients, by name


def _leaf_name(path) -> tuple[str, str]:
    """The last attribute name on a leaf's path and its sequence indices, e.g. ('dw', '[1]')."""
    names = [k.name for k in path if isinstance(k, jax.tree_util.GetAttrKey)]
    index = "".join(f"[{k.idx}]" for k in path if isinstance(k, jax.tree_util.SequenceKey))
    return (names[-1] if names else ""), index


def drag_coefficients(drag: AbstractDissipation | None) -> dict[str, float]:
    """The coefficients of a dissipation by name: `QuadraticDrag` gives `dv1..dv3`,
    `dw1..dw3`; `ViscousTorque` `c1..c3`; `SpinLoad` `c_e`; a `Dissipations` the names of
    its terms (prefixed by `terms[i].` where two terms share a name)."""
    if drag is None:
        return {}
    leaves = jax.tree_util.tree_flatten_with_path(drag)[0]
    raw = []
    for path, leaf in leaves:
        base, index = _leaf_name(path)
        arr = np.asarray(leaf, np.float64)
        comps = [""] if arr.ndim == 0 else [str(i + 1) for i in range(arr.size)]
        for i, c in enumerate(comps):
            raw.append((base + c, index, float(arr.ravel()[i])))
    counts: dict[str, int] = {}
    for n, _, _ in raw:
        counts[n] = counts.get(n, 0) + 1
    return {(n if counts[n] == 1 else f"terms{idx}.{n}"): v for n, idx, v in raw}


def _rebuild_drag(drag, values: Mapping, names: Sequence[str]):
    """`drag` with its coefficients replaced by `values` (name -> traced scalar); `names`
    are `drag_coefficients(drag)`'s, in order."""
    if drag is None:
        return None
    leaves, treedef = jax.tree_util.tree_flatten(drag)
    out, j = [], 0
    for leaf in leaves:
        arr = jnp.asarray(leaf, jnp.float64)
        n = max(arr.size, 1)
        vals = [values[names[j + i]] for i in range(n)]
        j += n
        out.append(jnp.stack(vals).reshape(arr.shape) if arr.ndim else vals[0])
    return jax.tree_util.tree_unflatten(treedef, out)


class _Shifted(AbstractExcitation):
    """The platform seen with a clock offset: `accel(t) = inner.accel(t + shift)`."""

    inner: AbstractExcitation
    shift: jax.Array

    def accel(self, t):
        return self.inner.accel(t + self.shift)

    def peak_accel(self):
        return self.inner.peak_accel()


# ---------------------------------------------------------------------------------
# the fitted quantities


@dataclasses.dataclass(frozen=True)
class _Spec:
    """The static description of a fit: which names are free, how each is transformed."""

    theta_names: tuple  # the free non-state parameters, in fit order
    log: tuple  # bool per theta name: fitted as log
    fixed: tuple  # the names of every non-free parameter (their values are an argument)
    inertia: str
    drag_names: tuple
    variables: tuple  # the fitted variables of the record


def _theta_to_values(theta, fixed, spec: _Spec) -> dict:
    """Every parameter's value from the free ones (`theta`, internal coordinates) and
    `fixed`: the values of the fixed ones, then the scales of the free ones (traced, so a
    new starting point does not compile a new program)."""
    n_f = len(spec.fixed)
    vals = {k: fixed[i] for i, k in enumerate(spec.fixed)}
    for i, name in enumerate(spec.theta_names):
        z = theta[i]
        vals[name] = jnp.exp(z) if spec.log[i] else z * fixed[n_f + i]
    return vals


def _model_of(theta, fixed, spec: _Spec, drag, base, g):
    vals = _theta_to_values(theta, fixed, spec)
    body = body_from_parameters({k: vals[k] for k in _model_parameters(spec.inertia)}, spec.inertia)
    d = _rebuild_drag(drag, vals, spec.drag_names)
    b = None if base is None else _Shifted(base, vals["time_offset"])
    bias = jnp.stack([vals[k] for k in NUISANCES[:3]])
    return Model(body, b, d, g), bias


def _state(s):
    """(w1, w2, w3, u1, u2) -> the 6-state, u3 = -sqrt(1 - u1^2 - u2^2)."""
    u3 = -jnp.sqrt(jnp.maximum(1.0 - s[3] ** 2 - s[4] ** 2, 1e-12))
    return jnp.concatenate([s[:3], s[3:5], u3[None]])


def _observe(ys, bias, variables):
    cols = {
        "w1": ys[:, 0] + bias[0],
        "w2": ys[:, 1] + bias[1],
        "w3": ys[:, 2] + bias[2],
        "u1": ys[:, 3],
        "u2": ys[:, 4],
        "u3": ys[:, 5],
        "spin": -jnp.sum(ys[:, :3] * ys[:, 3:], axis=1),
    }
    return jnp.stack([cols[v] for v in variables], axis=1)


def _segment(theta, fixed, s, t0, t1, ts, spec, drag, base, g, rtol, atol, dtmax, max_steps):
    """One segment: predictions at `ts`, the state at `t1` and the status."""
    import diffrax

    model, bias = _model_of(theta, fixed, spec, drag, base, g)
    out = integrate(
        _state(s),
        t0=t0,
        t1=t1,
        args=model,
        stepping=Adaptive(rtol, atol, dtmax, diffrax.Dopri8()),
        ts=ts,
        max_steps=max_steps,
        adjoint=diffrax.ForwardMode(),
    )
    return _observe(out.ys, bias, spec.variables), out.y1, out.status


@functools.partial(jax.jit, static_argnames=("spec", "max_steps"))
def _segments(theta, fixed, S, t0, t1, ts, drag, base, g, rtol, atol, dtmax, *, spec, max_steps):
    """All segments (vmapped): predictions (K, L, V), end states (K, 6), statuses, and
    their forward-mode derivatives with respect to theta and s_k (one program: a fit
    compiles once per record shape)."""

    def f(th, s, a, b, tk):
        p, e, status = _segment(th, fixed, s, a, b, tk, spec, drag, base, g, rtol, atol, dtmax, max_steps)
        return (p, e), (p, e, status)  # the values ride along as aux: one integration traced, not two

    jac, (pred, end, status) = jax.vmap(jax.jacfwd(f, argnums=(0, 1), has_aux=True), in_axes=(None, 0, 0, 0, 0))(
        theta, S, t0, t1, ts
    )
    return pred, end, status, jac


# ---------------------------------------------------------------------------------
# the result


@dataclasses.dataclass(frozen=True)
class MotionFit:
    """What `identify_motion` found.

    **Fields:**

    - `body`: the fitted `Rattleback`.
    - `y0`: the fitted (or given) initial state, shape (6,).
    - `drag`: the fitted dissipation (`None` without one).
    - `params`: name -> fitted value of every free parameter (SI units, see `units`).
    - `intervals`: name -> (low, high), 95 % (`-inf`/`inf` where the record does not
        pin a parameter down at all).
    - `std`: name -> standard error (for log-fitted parameters, of the value, to first order).
    - `units`: name -> unit.
    - `correlation`: (n, n) correlation matrix of the free parameters, order of `params`
        (NaN rows for parameters in a direction the record does not determine).
    - `unidentifiable`: tuple of tuples of parameter names: each a parameter, or a
        combination of parameters, that the record cannot pin down (its relative 95 %
        half-width exceeds `UNIDENTIFIABLE_HALF_WIDTH`, or it leaves the residuals
        unchanged altogether).
    - `unidentifiable_reasons`: one sentence per entry of `unidentifiable`.
    - `fitted`: an `xarray.Dataset` of the fitted motion at the record's times.
    - `residuals`: an `xarray.Dataset`, measured minus fitted (record units).
    - `record`: the record as read (SI units).
    - `noise`: variable -> the standard deviation used.
    - `rms_normalised`: root mean square of the residuals divided by the noise
        (about 1 when the model and the stated noise are right).
    - `continuity`: the largest mismatch at a segment boundary divided by the noise.
    - `integration_error`: the largest change of the fitted motion when the
        integration tolerances are tightened 100x, divided by the noise (the fitted
        trajectory is accurate enough when this is well below 1).
    - `segments`: number of shooting segments; `iterations`: solver iterations;
        `converged`: the least-squares solver's verdict; `message`: its message.
    - `seconds`: wall time of the fit.
    """

    body: Rattleback
    y0: np.ndarray
    drag: AbstractDissipation | None
    params: dict
    intervals: dict
    std: dict
    units: dict
    correlation: np.ndarray
    unidentifiable: tuple
    unidentifiable_reasons: tuple
    fitted: xr.Dataset
    residuals: xr.Dataset
    record: xr.Dataset
    noise: dict
    rms_normalised: float
    continuity: float
    integration_error: float
    segments: int
    iterations: int
    converged: bool
    message: str
    seconds: float

    def summary(self) -> str:
        """The fit in words: each parameter with its interval, then what is not pinned down."""
        rec = self.record
        t = np.asarray(rec["time"].values)
        lines = [
            f"identify_motion: {len(self.params)} free parameters from {t.size} samples of "
            f"{', '.join(self.noise)} over {t[-1] - t[0]:.3g} s ({self.segments} shooting segments, "
            f"{self.iterations} iterations, {'converged' if self.converged else 'NOT converged: ' + self.message})",
            f"  residuals / noise: rms {self.rms_normalised:.3g} (about 1 when model and noise are right); "
            f"integration error {self.integration_error:.2g} of the noise; segment continuity {self.continuity:.2g}",
        ]
        if self.rms_normalised > 1.5:
            lines.append(
                "  the residuals are larger than the stated noise: the model or the noise levels do not fit the "
                "record, and the intervals below are too narrow"
            )
        if self.integration_error > 0.1:
            lines.append("  the integration error is not small against the noise: tighten rtol")
        w = max(len(k) for k in self.params) if self.params else 4
        for k, v in self.params.items():
            lo, hi = self.intervals[k]
            lines.append(f"  {k:<{w}} = {v:.6g} {self.units[k]}   95 %: [{lo:.6g}, {hi:.6g}]")
        if self.unidentifiable:
            lines.append("not identifiable from this record:")
            for names, why in zip(self.unidentifiable, self.unidentifiable_reasons):
                lines.append(f"  {', '.join(names)}: {why}")
        else:
            lines.append("every free parameter is pinned down by the record")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()

    def plot(self, path, title: str = ""):
        """Measured (dots) against fitted (lines) motion, one panel per variable; a PNG."""
        return plot_motion_fit(self, path, title=title)


# ---------------------------------------------------------------------------------
# the fit


def _expand_free(free, allowed: Sequence[str]) -> tuple:
    if isinstance(free, str):
        free = [s for s in free.replace(" ", "").split(",") if s]
    try:
        free = list(free)
    except TypeError:
        raise TypeError(f"free must be a list of parameter names, got {type(free).__name__}") from None
    out: list[str] = []
    for name in free:
        if not isinstance(name, str):
            raise TypeError(f"free must hold parameter names (str), got {name!r}")
        names = _GROUPS.get(name, (name,))
        for n in names:
            if n not in allowed and n not in STATE_NAMES:
                raise ValueError(
                    f"free names {n!r}, which is not a parameter of this fit; choose from {', '.join(allowed)}, "
                    f"'y0' (the initial state) and the groups {', '.join(k for k in _GROUPS if k != 'y0')}"
                )
            if n not in out:
                out.append(n)
    if not out:
        raise ValueError("free is empty: name at least one parameter to fit")
    return tuple(out)


def _check_noise(noise, variables) -> dict:
    if not isinstance(noise, Mapping):
        raise TypeError(f"noise must be a dict variable -> standard deviation, got {type(noise).__name__}")
    extra = [k for k in noise if k not in variables]
    if extra:
        raise ValueError(f"noise names {extra}, which the record does not hold; the record has {', '.join(variables)}")
    missing = [v for v in variables if v not in noise]
    if missing:
        raise ValueError(
            f"noise lacks the standard deviation of {missing} ({', '.join(MOTION_UNITS[v] for v in missing)}); "
            "give one for every variable of the record"
        )
    out = {}
    for v in variables:
        check_positive(f"noise[{v!r}]", noise[v], MOTION_UNITS[v])
        x = float(noise[v])
        if not math.isfinite(x):
            raise ValueError(f"noise[{v!r}] must be finite, got {noise[v]!r} ({MOTION_UNITS[v]})")
        out[v] = x
    return out


#: Default segment length, in periods of the fastest rocking mode of the starting body.
SEGMENT_PERIODS = 2.5


def default_segment(body: Rattleback, g: float = G) -> float:
    """The default shooting segment (s): `SEGMENT_PERIODS` periods of the body's fastest
    rocking mode at upright rest. Over a segment the phase error of a body whose
    frequencies are 10-20 % off stays below a cycle, so each segment starts near the
    data and the fit converges from a rough guess (measured in docs/identify_motion.md)."""
    from ._linear import rest_eigenvalues

    lam = np.asarray(rest_eigenvalues(body, g))
    f = float(np.max(np.abs(np.imag(lam)))) / (2 * np.pi)
    return SEGMENT_PERIODS / f if f > 0 else 1.0


def _boundaries(t: np.ndarray, segment: float) -> np.ndarray:
    """Indices of the segment boundaries, about `segment` seconds apart, each segment
    holding at least 4 samples."""
    span = t[-1] - t[0]
    k = max(1, min(int(round(span / segment)), (t.size - 1) // 4))
    return np.unique(np.round(np.linspace(0, t.size - 1, k + 1)).astype(int))


def identify_motion(
    record,
    init: Rattleback,
    *,
    free,
    noise: Mapping[str, float],
    y0=None,
    base: AbstractExcitation | None = None,
    drag: AbstractDissipation | None = None,
    inertia: str = "principal",
    g: float = G,
    segment: float | None = None,
    rtol: float = 1e-9,
    atol: float = 1e-11,
    max_steps: int = 100_000,
    max_iterations: int = 200,
    progress: bool = False,
) -> MotionFit:
    r"""Fit a rattleback's body, dissipation, initial state and sensor nuisances to a record of its motion.

    **Arguments:**

    - `record`: the measured motion: an `xarray.Dataset` or a CSV / NetCDF path with
        `time` (s) and some of `w1, w2, w3` (rad/s), `u1, u2, u3` (the upward vertical in
        body axes) and `spin` (rad/s); see `read_motion_record`.
    - `init`: the starting guess of the body (a `Rattleback`). Parameters not in `free`
        keep its values.
    - `free`: the names to fit: body parameters (`mass`, `a1`, `a2`, `a3`, `delta`,
        `com_offset`, `I11`, `I22`, `I33`: those of the `inertia` model), the dissipation's
        coefficients (`drag_coefficients(drag)`, e.g. `dw3`, `c_e`), `"y0"` (the initial
        state), `gyro_bias_w1..3`, `time_offset` (s, the platform's clock minus the
        record's), and the groups `"inertia"`, `"axes"`, `"gyro_bias"`.
    - `noise`: variable -> standard deviation of its measurement noise (record units), for
        every variable of the record.
    - `y0`: the initial state at the record's first time (shape (6,)); the starting guess
        when `"y0"` is free (default: the first sample of the record, where it has w and u).
    - `base`: the platform: `None` (at rest), a `Sinusoid` or a `RecordedAccel`, on the
        record's clock (up to `time_offset`).
    - `drag`: the dissipation (its coefficients are the starting guess of free ones).
    - `inertia`: `"principal"` (default: the moments are parameters of their own),
        `"solid_ellipsoid"` or `"semi_ellipsoid"` (moments from the shape and mass), as in
        `identify`.
    - `g`: gravity (m/s^2).
    - `segment`: length of a shooting segment (s); default `default_segment(init, g)`,
        2.5 periods of the fastest rocking mode.
    - `rtol`, `atol`: integration tolerances (the result reports whether the fitted motion
        is accurate enough for the noise).
    - `max_steps`: step limit per segment; `max_iterations`: solver iterations.
    - `progress`: report each iteration's cost on stderr.

    **Returns:**

    A `MotionFit`; `print(fit)` says each parameter with its 95 % interval and what the
    record cannot pin down.

    **Raises:**

    `ValueError` / `TypeError` naming the argument for bad input (before any
    integration): unknown or repeated names in `free`, noise missing or not positive, a
    record too short for the number of free parameters, a free positive parameter or
    coefficient that starts at zero, a base at or above g. `RuntimeError` if the
    integration fails at the starting point.
    """
    import xarray as xr

    t_start = _time.perf_counter()
    check_choice("inertia", inertia, INERTIA_MODELS)
    if not isinstance(init, Rattleback):
        raise TypeError(f"init must be a rattlejax Rattleback (the starting guess), got {type(init).__name__}")
    if init.mass.ndim:
        raise ValueError("init must be one body, not a batch")
    check_body(init, warn_unstable=False)
    check_positive("g", g, "m/s^2")
    if base is not None:
        check_excitation(base, g=g)
    if drag is not None and not isinstance(drag, AbstractDissipation):
        raise TypeError(f"drag must be a rattlejax dissipation (e.g. QuadraticDrag) or None, got {type(drag).__name__}")
    check_positive("rtol", rtol)
    check_positive("atol", atol)
    check_int("max_steps", max_steps, minimum=1)
    check_int("max_iterations", max_iterations, minimum=1)
    if segment is not None:
        check_positive("segment", segment, "s")
    rec = read_motion_record(record)
    variables = tuple(v for v in MOTION_VARIABLES if v in rec)
    sig = _check_noise(noise, variables)

    body_names = _model_parameters(inertia)
    coeffs = drag_coefficients(drag)
    allowed = tuple(body_names) + tuple(coeffs) + NUISANCES
    names = _expand_free(free, allowed)
    state_free = any(n in STATE_NAMES for n in names)
    if state_free and not all(n in names for n in STATE_NAMES):
        raise ValueError("free names part of the initial state; free 'y0' for all of it (w1, w2, w3, u1, u2)")
    theta_names = tuple(n for n in names if n not in STATE_NAMES)

    t = np.asarray(rec["time"].values, np.float64)
    data = np.stack([np.asarray(rec[v].values, np.float64) for v in variables], axis=1)
    n_obs = data.size
    n_free = len(names)
    if n_obs < 3 * n_free:
        raise ValueError(
            f"the record is too short for {n_free} free parameters: {t.size} samples of {len(variables)} "
            f"variables give {n_obs} numbers; give at least {3 * n_free} (a longer record, or fewer free names)"
        )

    # values of every parameter at the start
    v0 = {
        "mass": float(init.mass),
        "a1": float(init.semi_axes[0]),
        "a2": float(init.semi_axes[1]),
        "a3": float(init.semi_axes[2]),
        "delta": float(init.delta),
        "com_offset": float(init.com_offset),
        "I11": float(init.principal_inertia[0]),
        "I22": float(init.principal_inertia[1]),
        "I33": float(init.principal_inertia[2]),
        **coeffs,
        **{k: 0.0 for k in NUISANCES},
    }
    # internal coordinates: log for the body's positive parameters; value / scale for the
    # rest, dissipation coefficients included (a weakly determined coefficient then gets
    # an honest symmetric interval, which may reach below zero, instead of running off
    # to zero or infinity in log)
    log, scale = [], []
    for n in theta_names:
        positive = n in _BODY_POSITIVE
        if (positive or n in coeffs) and not v0[n] > 0:
            raise ValueError(
                f"{n} starts at {v0[n]!r}; give it a positive starting value (its scale in the fit is the start)"
            )
        log.append(bool(positive))
        if positive:
            scale.append(1.0)
        elif n in coeffs:
            scale.append(v0[n])
        else:
            scale.append(
                {"delta": 0.1, "com_offset": max(v0["a3"], 1e-6), "time_offset": 1e-3}.get(n, sig.get("w1", 0.01))
            )
    fixed_names = [k for k in list(body_names) + list(coeffs) + list(NUISANCES) if k not in theta_names]
    spec = _Spec(
        theta_names=theta_names,
        log=tuple(log),
        fixed=tuple(fixed_names),
        inertia=inertia,
        drag_names=tuple(coeffs),
        variables=variables,
    )
    fixed_values = jnp.asarray([v0[k] for k in fixed_names] + list(scale), jnp.float64)
    theta0 = np.array([math.log(v0[n]) if lg else v0[n] / s for n, lg, s in zip(theta_names, log, scale)])

    # the initial state
    if y0 is None:
        if not state_free:
            raise ValueError("y0 is needed when the initial state is not free; give y0=... or free 'y0'")
        if not all(k in variables for k in ("w1", "w2", "w3")):
            raise ValueError("the record has no w1, w2, w3 to start the initial state from; give y0=...")
        u_first = (
            np.array([rec["u1"].values[0], rec["u2"].values[0], rec["u3"].values[0]])
            if all(k in variables for k in ("u1", "u2", "u3"))
            else np.array([0.0, 0.0, -1.0])
        )
        y0 = np.concatenate([data[0, :3], u_first / np.linalg.norm(u_first)])
    check_state(y0)
    y0 = np.asarray(y0, np.float64)
    if y0[5] >= 0:
        raise ValueError(f"y0 must have the body on its lower side (u3 < 0), got u3 = {y0[5]!r}")

    # segments: boundary indices b_0 = 0 < ... < b_K = N-1; segment k saves samples b_k..b_{k+1}-1
    # (the last one through N-1) and ends at t[b_{k+1}]
    bidx = _boundaries(t, default_segment(init, g) if segment is None else float(segment))
    K = bidx.size - 1
    counts = [bidx[k + 1] - bidx[k] + (1 if k == K - 1 else 0) for k in range(K)]
    L = max(counts)
    ts = np.empty((K, L))
    mask = np.zeros((K, L), bool)
    obs = np.zeros((K, L, len(variables)))
    for k in range(K):
        i0, n = bidx[k], counts[k]
        ts[k, :n] = t[i0 : i0 + n]
        ts[k, n:] = t[bidx[k + 1]]
        mask[k, :n] = True
        obs[k, :n] = data[i0 : i0 + n]
    t0s, t1s = t[bidx[:-1]], t[bidx[1:]]
    wvec = np.array([1.0 / sig[v] for v in variables])

    dtmax = default_dtmax(base) if base is not None else float("inf")
    args = (jnp.asarray(t0s), jnp.asarray(t1s), jnp.asarray(ts), drag, base, jnp.asarray(g, jnp.float64))
    tol = (jnp.asarray(rtol, jnp.float64), jnp.asarray(atol, jnp.float64), jnp.asarray(dtmax, jnp.float64))

    def run(theta, S, r_tol=tol[0], a_tol=tol[1]):
        out = _segments(
            jnp.asarray(theta),
            fixed_values,
            jnp.asarray(S),
            *args,
            r_tol,
            a_tol,
            tol[2],
            spec=spec,
            max_steps=int(max_steps),
        )
        return jax.tree_util.tree_map(np.asarray, out)

    # segment starting states: the start of a simulation of the guess, with the measured
    # w and u where the record has them
    S0 = np.zeros((K, 5))
    have_w = all(v in variables for v in ("w1", "w2", "w3"))
    have_u = all(v in variables for v in ("u1", "u2", "u3"))
    Sg = np.tile(y0[:5], (K, 1)) if (have_w and have_u) else _chain_guess(run, theta0, y0, K)
    for k in range(K):
        S0[k] = Sg[k]
        i = bidx[k]
        if have_w:
            S0[k, :3] = data[i, :3]
        if have_u:
            u = np.array([rec["u1"].values[i], rec["u2"].values[i], rec["u3"].values[i]])
            u = u / np.linalg.norm(u)
            if u[2] < 0:
                S0[k, 3:5] = u[:2]
    S0[0] = y0[:5]

    n_th = theta0.size
    n_p = n_th + (5 if state_free else 0)
    s_off = 0 if state_free else 1  # with a fixed y0, segment 0 does not have a free start
    n_s = K - s_off
    n_v = len(variables)
    wmask = (wvec[None, None, :] * mask[..., None]).reshape(K, L * n_v)  # (K, L*V)

    def evaluate(theta, S):
        """Residuals and sensitivities of every segment, or None where a solve fails."""
        pred, end, status, jac = run(theta, S)
        ok = bool(np.all(status == int(LaneStatus.successful._value)))  # pyright: ignore[reportAttributeAccessIssue]
        r = ((pred - obs).reshape(K, L * n_v)) * wmask
        if not ok or not (np.all(np.isfinite(r)) and np.all(np.isfinite(end))):
            return None
        (jp_t, jp_s), (je_t, je_s) = jac
        return {
            "pred": pred,
            "r": r,
            "mismatch": end[:-1, :5] - S[1:],
            "Jt": jp_t.reshape(K, L * n_v, n_th) * wmask[..., None],
            "Js": jp_s.reshape(K, L * n_v, 5) * wmask[..., None],
            "A": je_s[:, :5, :],  # d end[:5] / d s_k
            "B": je_t[:, :5, :],  # d end[:5] / d theta
        }

    def condensed(ev):
        """The Jacobian of the data residuals with respect to p = (theta, s_0) once the
        linearised continuity conditions eliminate s_1..s_{K-1} (the segment sensitivities
        chained: at a solution, where the mismatches vanish, the Jacobian of a single
        shooting from s_0)."""
        M = np.zeros((5, n_p))  # d s_k / d p
        if state_free:
            M[:, n_th:] = np.eye(5)
        E = np.zeros((n_th, n_p))
        E[:, :n_th] = np.eye(n_th)
        rows = []
        for k in range(K):
            rows.append(ev["Jt"][k] @ E + ev["Js"][k] @ M)
            M = ev["B"][k] @ E + ev["A"][k] @ M
        return np.vstack(rows)

    n_x = n_th + 5 * n_s
    th_idx = np.arange(n_th)

    def s_idx(k):
        return np.arange(n_th + (k - s_off) * 5, n_th + (k - s_off) * 5 + 5) if k >= s_off else np.arange(0)

    def cost(ev, w_c) -> float:
        return 0.5 * float(np.sum(ev["r"] ** 2)) + 0.5 * float(np.sum((ev["mismatch"] * w_c) ** 2))

    def normal_equations(ev, w_c):
        """J^T J and J^T r of the penalised problem (data rows, then continuity rows
        (end_k - s_{k+1}) * w_c), accumulated segment by segment without forming J."""
        H = np.zeros((n_x, n_x))
        gv = np.zeros(n_x)
        eye5 = np.eye(5)
        for k in range(K):
            idx = np.concatenate([th_idx, s_idx(k)])
            Jk = np.hstack([ev["Jt"][k], ev["Js"][k]]) if k >= s_off else ev["Jt"][k]
            H[np.ix_(idx, idx)] += Jk.T @ Jk
            gv[idx] += Jk.T @ ev["r"][k]
            if k < K - 1:
                parts = [ev["B"][k]] + ([ev["A"][k]] if k >= s_off else []) + [-eye5]
                C = np.hstack(parts) * w_c[:, None]
                idx2 = np.concatenate([th_idx, s_idx(k), s_idx(k + 1)])
                H[np.ix_(idx2, idx2)] += C.T @ C
                gv[idx2] += C.T @ (ev["mismatch"][k] * w_c)
        return H, gv

    noise_scale = np.array([sig.get("w1", min(sig.values()))] * 3 + [sig.get("u1", min(sig.values()))] * 2)
    theta, S = theta0.copy(), S0.copy()
    ev = evaluate(theta, S)
    if ev is None:
        raise RuntimeError(
            "the integration fails at the starting point (a segment did not reach its end); check init, y0 and "
            "the base, or shorten segment="
        )
    iterations, converged, message = 0, False, "the iteration limit was reached"
    # Levenberg-Marquardt on the penalised problem, the continuity weight raised in stages
    # (mismatches first allowed at the noise level, which keeps the first steps well
    # conditioned, then at 1 %, then at CONTINUITY of the noise)
    stages = (1.0, 1e-2, CONTINUITY) if K > 1 else (1.0,)
    for si, level in enumerate(stages):
        w_c = 1.0 / (level * noise_scale)
        last = si == len(stages) - 1
        f = cost(ev, w_c)
        H, gv = normal_equations(ev, w_c)
        mu, nu = 1e-3, 2.0
        stage_done = False
        while iterations < max_iterations:
            dg = np.maximum(np.diag(H), 1e-12 * max(float(np.max(np.diag(H))), 1e-300))
            try:
                dx = -np.linalg.solve(H + mu * np.diag(dg), gv)
            except np.linalg.LinAlgError:
                mu *= nu
                nu *= 2.0
                continue
            predicted = -float(gv @ dx + 0.5 * dx @ H @ dx)
            if predicted < (1e-4 if last else 1e-2) + 1e-12 * f:
                stage_done = True
                break
            iterations += 1
            th_new = theta + dx[:n_th]
            S_new = S.copy()
            S_new[s_off:] += dx[n_th:].reshape(n_s, 5)
            trial = evaluate(th_new, S_new)
            f_new = np.inf if trial is None else cost(trial, w_c)
            rho = (f - f_new) / predicted
            if rho > 0:
                theta, S, ev, f = th_new, S_new, trial, f_new
                H, gv = normal_equations(ev, w_c)
                mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
            else:
                mu *= nu
                nu *= 2.0
                if mu > 1e12:
                    stage_done = True  # no step lowers the cost: a minimum to the integration's resolution
                    break
            if progress:
                print(
                    f"identify_motion: iteration {iterations} (continuity at {level:g} of the noise), cost {f:.8g}",
                    file=sys.stderr,
                    flush=True,
                )
        if not stage_done:
            break
        if last:
            converged = True
            message = "the cost cannot decrease by more than 1e-4 (noise units)"
    pred = ev["pred"]
    # the single-shooting Jacobian: the condensed one at the solution
    Jss = condensed(ev)
    p_names = list(theta_names) + (list(STATE_NAMES) if state_free else [])
    values_z = np.concatenate([theta, S[0] if state_free else []])
    is_log = list(log) + ([False] * 5 if state_free else [])
    zscale = list(scale) + ([1.0] * 5 if state_free else [])
    # physical values and their "relative" scales (for what counts as pinned down)
    phys = np.array([math.exp(z) if lg else z * s for z, lg, s in zip(values_z, is_log, zscale)])
    # Jacobian with respect to internal coordinates: log for positive, value/scale otherwise
    # (the theta columns are already in these coordinates; the state columns in values)
    ref = []
    for n, val in zip(p_names, phys):
        if n in _BODY_POSITIVE or n in coeffs:
            ref.append(1.0)  # log coordinates, or value / starting value: relative already
        elif n == "delta":
            ref.append(max(abs(val), 0.01) / 0.1)
        elif n == "com_offset":
            ref.append(1.0)  # z = h / a3
        elif n == "time_offset":
            ref.append(max(float(np.median(np.diff(t))), 1e-6) / 1e-3)
        elif n.startswith("gyro_bias"):
            ref.append(1.0)  # z = bias / gyro noise
        elif n in STATE_NAMES[:3]:
            ref.append(max(sig.get("w1", 1e-2), 1e-3))
        else:  # y0_u1, y0_u2
            ref.append(max(sig.get("u1", 1e-2), 1e-3))
    ref = np.asarray(ref)
    Jn = Jss * ref[None, :]  # in units of each parameter's reference scale
    U, sv, Vt = np.linalg.svd(Jn, full_matrices=False)
    smax = sv[0] if sv.size else 1.0
    null = sv <= 1e-9 * smax
    inv = np.where(null, 0.0, 1.0 / np.where(null, 1.0, sv))
    cov_n = (Vt.T * inv**2) @ Vt
    std_n = np.sqrt(np.diag(cov_n))
    in_null = np.zeros(n_p, bool)
    for i in np.where(null)[0]:
        in_null |= np.abs(Vt[i]) > 1e-3
    std_n = np.where(in_null, np.inf, std_n)
    std_z = std_n * ref
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_n / np.outer(np.sqrt(np.diag(cov_n)), np.sqrt(np.diag(cov_n)))
    corr[in_null, :] = np.nan
    corr[:, in_null] = np.nan

    params, intervals, stds, units = {}, {}, {}, {}
    for i, n in enumerate(p_names):
        z = values_z[i]
        if is_log[i]:
            lo, hi = math.exp(z - _Z95 * std_z[i]), math.exp(z + _Z95 * std_z[i])
            sd = phys[i] * std_z[i]
        else:
            s = zscale[i]
            lo, hi = (z - _Z95 * std_z[i]) * s, (z + _Z95 * std_z[i]) * s
            sd = std_z[i] * s
        params[n] = float(phys[i])
        intervals[n] = (float(lo), float(hi))
        stds[n] = float(sd)
        units[n] = _UNITS.get(n, _coeff_unit(n))

    # what the record cannot pin down: directions whose 95 % half-width exceeds the threshold
    groups, reasons = [], []
    for i in range(sv.size):
        hw = np.inf if null[i] else _Z95 / sv[i]
        if hw <= UNIDENTIFIABLE_HALF_WIDTH:
            continue
        v = Vt[i] / np.max(np.abs(Vt[i]))
        members = tuple(p_names[j] for j in range(n_p) if abs(v[j]) > 0.3)  # in parameter order
        if not members:
            continue
        signs = [v[p_names.index(m)] > 0 for m in members]
        all_log = all(m in _BODY_POSITIVE or m in coeffs for m in members)
        if null[i]:
            why = "changing it leaves the fitted motion unchanged"
            if members == ("time_offset",) and base is None:
                why += " (the platform rests, so the record has no clock to be offset against)"
            if len(members) > 1:
                why = "changing them together leaves the fitted motion unchanged"
                if all_log and len(set(signs)) == 1:
                    why += "; only their ratios enter the motion"
        else:
            why = f"the record pins it down only to about +-{100 * hw:.0f} % of its scale (95 %)"
        if len(members) > 1:
            direction = " ".join(f"{'+' if sg else '-'}{m}" for m, sg in zip(members, signs))
            why += f"; the direction is {direction}" + (" (in log)" if all_log else "")
        groups.append(members)
        reasons.append(why)

    # the fitted motion, its residuals and its integration error
    fitted_vals = np.concatenate([pred[k][mask[k]] for k in range(K)], axis=0)
    pred_tight, _, st_tight, _ = run(theta, S, tol[0] / 100.0, tol[1] / 100.0)
    tight_vals = np.concatenate([pred_tight[k][mask[k]] for k in range(K)], axis=0)
    integ = float(np.max(np.abs(tight_vals - fitted_vals) * wvec[None, :]))
    if not np.all(st_tight == int(LaneStatus.successful._value)):  # pyright: ignore[reportAttributeAccessIssue]
        integ = math.inf  # the tighter run failed: the accuracy is not established
    cont_n = float(np.max(np.abs(ev["mismatch"]))) / min(sig.values()) if K > 1 else 0.0
    resid = data - fitted_vals
    rms = float(np.sqrt(np.mean((resid * wvec[None, :]) ** 2)))

    model, _ = _model_of(jnp.asarray(theta), fixed_values, spec, drag, base, g)
    y0_fit = np.asarray(_state(jnp.asarray(S[0])))
    attrs = {"source": "rattlejax.identify_motion"}
    fitted = xr.Dataset(
        {v: ("time", fitted_vals[:, j], {"units": MOTION_UNITS[v]}) for j, v in enumerate(variables)},
        coords={"time": ("time", t, {"units": "s"})},
        attrs=attrs,
    )
    residuals = xr.Dataset(
        {v: ("time", resid[:, j], {"units": MOTION_UNITS[v]}) for j, v in enumerate(variables)},
        coords={"time": ("time", t, {"units": "s"})},
        attrs=attrs,
    )
    return MotionFit(
        body=jax.tree_util.tree_map(lambda a: jnp.asarray(np.asarray(a)), model.body),
        y0=y0_fit,
        drag=None if model.drag is None else jax.tree_util.tree_map(lambda a: jnp.asarray(np.asarray(a)), model.drag),
        params=params,
        intervals=intervals,
        std=stds,
        units=units,
        correlation=corr,
        unidentifiable=tuple(groups),
        unidentifiable_reasons=tuple(reasons),
        fitted=fitted,
        residuals=residuals,
        record=rec,
        noise=sig,
        rms_normalised=rms,
        continuity=cont_n,
        integration_error=integ,
        segments=K,
        iterations=iterations,
        converged=converged,
        message=message,
        seconds=_time.perf_counter() - t_start,
    )


def _chain_guess(run, theta0, y0, K):
    """Segment starts of one simulation of the starting guess: each segment starts where
    the previous one ends (K runs of the vmapped segments, each adding one segment)."""
    S = np.tile(np.asarray(y0[:5]), (K, 1))
    for k in range(1, K):
        _, end, status, _ = run(theta0, S)
        e = end[k - 1]
        if not np.all(np.isfinite(e)) or e[5] >= 0:
            break
        S[k:] = e[:5]
    return S


def _coeff_unit(name: str) -> str:
    base = name.split(".")[-1].rstrip("0123456789")
    return {"dv": "kg/m", "dw": "kg m^2", "c": "N m s", "c_e": "N m s"}.get(base, "")


def plot_motion_fit(fit: MotionFit, path, title: str = ""):
    """Measured (dots) against fitted (lines) motion, one panel per variable, and the
    normalised residuals; written as a PNG to `path`."""
    import pathlib

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path = pathlib.Path(os.fspath(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    variables = list(fit.noise)
    fig = Figure(figsize=(9, 1.8 * len(variables) + 1.0))
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(variables), 1, sharex=True, squeeze=False)[:, 0]
    t = np.asarray(fit.record["time"].values)
    for ax, v in zip(axes, variables):
        ax.plot(t, np.asarray(fit.record[v].values), ".", ms=1.5, color="0.55", label="measured")
        ax.plot(t, np.asarray(fit.fitted[v].values), lw=0.9, color="C3", label="fitted")
        ax.set_ylabel(f"{v} ({MOTION_UNITS[v]})")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(
        title or f"identify_motion: measured and fitted motion (rms residual / noise {fit.rms_normalised:.2f})"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path
