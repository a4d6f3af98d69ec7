r"""The stepping and accuracy options of every batch entry point, and the shared lane plan.

`sweep`, `harvest`, `harvested_power`, `harvest_dataset`, `design_harvester`,
`verification_sweep` and the sensor functions (`array_response`, `read_array`,
`baseline_spins`, `characterise`) take the same eight keyword arguments, with the same
names, units and defaults (`STEPPING_DEFAULTS`), checked by one validator
(`plan_stepping`):

| option | default | meaning |
|---|---|---|
| `method` | `"auto"` | `"auto"`, an adaptive solver (`"dopri8"`, `"tsit5"`, `"dopri5"`) or a fixed-step one (`"fixed-dopri8"`, `"fixed-tsit5"`, `"fixed-dopri5"`, `"rk4"`) |
| `tol` | `None` | target spin error (rad/s) of `sweep`'s `"auto"` (default 1e-6): each lane's estimate decides and the lanes that miss it are refined |
| `rtol`, `atol` | 1e-8, 1e-10 | adaptive tolerances |
| `dtmax_periods` | 0.1 | adaptive largest step, as a fraction of the shortest forcing period |
| `max_steps` | `None` | adaptive step limit per lane; default from the horizon: `max(16 t1 f_max / dtmax_periods, 20000)` (200,000 where it is unknown: under `jax.jit`, or a base with no frequency) |
| `steps_per_period` | `None` | fixed-step density: `dt = 1 / (steps_per_period max(f, f_body))` (default `DEFAULT_STEPS_PER_PERIOD`) |
| `dt_max` | `None` | largest step (s) on either path: a cap on the fixed step and on the adaptive one |

`"auto"` is the method each entry point is built for (`AUTO_METHODS`): fixed-step Dopri8
sized by `tol` for `sweep` (whose lanes are refined to meet it), fixed-step Dopri8 for the
harvester design (its gradients go through the fixed-step loop), adaptive Dopri8 for the
rest. An entry point that cannot use an option's value says so, naming it
(`tol` outside `sweep`, a fixed-step method where only adaptive ones run, ...).

The rest of the shared plan is here too: `parse_method`, `method_for_tol`,
`lane_step_estimate` (a fixed-step lane's step count) and `body_mode_hz` (the body's fastest
rest mode, which that count resolves).
"""

from __future__ import annotations

import typing

import jax
import jax.numpy as jnp
import numpy as np

from ._accuracy import auto_steps_per_period
from ._batch.cache import DiskCached
from ._body import Rattleback
from ._checks import (
    as_real,
    check_below_g,
    check_finite,
    check_in_range,
    check_int,
    check_nonnegative,
    check_positive,
    check_scalar,
    check_state,
    is_traced,
)
from ._integrate import ADAPTIVE_SOLVERS as ADAPTIVE_METHODS
from ._integrate import FIXED_METHODS
from ._simulate import upright_state
from ._validate import check_body

#: Default fixed-step density (steps per period of max(base frequency, fastest body mode)),
#: chosen for a spin error at t = 10 s of about 1e-4 (rk4), 6e-5 (tsit5), 1e-7 (dopri8)
#: rad/s on the paper-I sweep (BENCHMARKS.md).
DEFAULT_STEPS_PER_PERIOD = {"rk4": 40.0, "tsit5": 16.0, "dopri5": 16.0, "dopri8": 10.0}

#: Most steps a lane may take (fixed-step count or adaptive step limit), checked before a run.
MAX_LANE_STEPS = 1e8

#: Default target spin error of `sweep(method="auto")` (rad/s).
DEFAULT_TOL = 1e-6

#: The stepping options every batch entry point takes, with their defaults.
STEPPING_DEFAULTS: dict[str, typing.Any] = dict(
    method="auto",
    tol=None,
    rtol=1e-8,
    atol=1e-10,
    dtmax_periods=0.1,
    max_steps=None,
    steps_per_period=None,
    dt_max=None,
)

#: What `method="auto"` means for each entry point (`"tol"`: sized by `tol`, see `method_for_tol`).
AUTO_METHODS = {
    "sweep": "tol",
    "harvest": "dopri8",
    "harvest_dataset": "dopri8",
    "design_harvester": "fixed-dopri8",
    "verification_sweep": "dopri8",
    "sensor": "dopri8",
}

#: The methods each entry point can run ("any", "adaptive" or "fixed").
_KINDS = {
    "sweep": "any",
    "harvest": "any",
    "harvest_dataset": "any",
    "design_harvester": "fixed",
    "verification_sweep": "adaptive",
    "sensor": "adaptive",
}

#: Why an entry point runs only one kind of method.
_WHY = {
    "design_harvester": "its gradients go through the fixed-step loop in forward mode",
    "verification_sweep": "it checks a design with a different, adaptive solver",
    "sensor": "a bank's lanes are read at given times by the adaptive solver",
}

#: The fewest adaptive steps a lane is allowed by default.
MIN_DEFAULT_STEPS = 20_000
#: The default adaptive step limit where the horizon or the forcing frequency is unknown.
UNKNOWN_HORIZON_STEPS = 200_000


class StepPlan(typing.NamedTuple):
    """The checked stepping options of one call (`plan_stepping`)."""

    requested: str  # the `method=` as given
    method: str  # the method actually run ("fixed-dopri8", "dopri8", ...; "rk4")
    core: str  # its tableau ("dopri8", "rk4", ...)
    adaptive: bool
    steps_per_period: float  # fixed-step density (for the adaptive path: unused)
    tol: float | None
    rtol: float
    atol: float
    dtmax_periods: float
    max_steps: int | None  # None: from the horizon (`adaptive_step_limit`)
    dt_max: float | None

    def step_limit(self, t1, fmax, entry: str = "run") -> int:
        """`max_steps`, or the default from the horizon and the highest frequency."""
        if self.max_steps is not None:
            return self.max_steps
        return adaptive_step_limit(t1, fmax, self.dtmax_periods, entry)


def adaptive_step_limit(t1, fmax, dtmax_periods, entry: str = "run") -> int:
    """Default adaptive step limit of a lane: `max(16 t1 fmax / dtmax_periods, 20000)` (16
    times the steps at the largest step), or 200,000 where the horizon or the frequency is
    unknown (under a trace, or a base with no frequency: `fmax` 0 or not finite).

    **Raises:**

    `ValueError` when it is above `MAX_LANE_STEPS` (before anything runs)."""
    if is_traced(t1, fmax, dtmax_periods) or not (np.isfinite(fmax) and fmax > 0):
        return UNKNOWN_HORIZON_STEPS
    est = max(16 * float(t1) * float(fmax) / float(dtmax_periods), MIN_DEFAULT_STEPS)
    if not est <= MAX_LANE_STEPS:
        raise ValueError(
            f"the adaptive step limit of this {entry} would be {est:.3g} steps a lane (16 t1 fmax / dtmax_periods), above the "
            f"{MAX_LANE_STEPS:.0e} a lane can take in reasonable time: lower t1 or the highest frequency, or "
            "raise dtmax_periods"
        )
    return int(est)


def check_tol(tol) -> None:
    """`tol`: a target spin error in rad/s, a real scalar in [1e-12, 1] (float64 gives no better)."""
    check_scalar("tol", tol, "rad/s")
    check_in_range("tol", tol, 1e-12, 1.0, "rad/s")


def method_for_tol(tol: float) -> tuple[str, float | None, float | None]:
    r"""`(method, steps_per_period, rtol)` of the first guess of `sweep(method="auto", tol=tol)`.

    Always fixed-step Dopri8 at `rattlejax._accuracy.auto_steps_per_period(tol)` steps per
    period ($8\,(1.35\times10^{-5}/\mathrm{tol})^{1/8}$, between 4.6 and 128; `rtol` None);
    each lane's error estimate then decides, and refines the lanes that miss `tol`.

    **Raises:**

    `ValueError` unless `tol` is a finite scalar in [1e-12, 1] rad/s.
    """
    check_tol(tol)
    return "fixed-dopri8", auto_steps_per_period(float(tol)), None


def parse_method(method: str, steps_per_period: float | None = None) -> tuple[str, bool, float]:
    """`(tableau, adaptive, steps_per_period)` of a batch `method=` name.

    **Raises:**

    `ValueError` naming the valid methods.
    """
    if method in ADAPTIVE_METHODS:
        return method, True, DEFAULT_STEPS_PER_PERIOD["rk4"] if steps_per_period is None else steps_per_period
    core = str(method).removeprefix("fixed-")
    if method == "rk4" or (str(method).startswith("fixed-") and core in FIXED_METHODS and core != "rk4"):
        return core, False, DEFAULT_STEPS_PER_PERIOD[core] if steps_per_period is None else steps_per_period
    valid = ["auto"] + list(ADAPTIVE_METHODS) + ["rk4"] + [f"fixed-{m}" for m in FIXED_METHODS if m != "rk4"]
    raise ValueError(f"method must be one of {valid}, got {method!r}")


def check_positive_option(name: str, val) -> None:
    """`val`: a finite real scalar > 0 (a Python or NumPy number, or a 0-d array)."""
    ok = not isinstance(val, (str, bytes, bool)) and np.ndim(val) == 0
    if ok:
        try:
            v = float(val)
        except (TypeError, ValueError):
            ok = False
        else:
            ok = bool(np.isfinite(v) and v > 0)
    if not ok:
        raise ValueError(f"{name} must be a finite scalar > 0, got {val!r}")


def plan_stepping(
    entry: str,
    *,
    method="auto",
    tol=None,
    rtol=1e-8,
    atol=1e-10,
    dtmax_periods=0.1,
    max_steps=None,
    steps_per_period=None,
    dt_max=None,
) -> StepPlan:
    """Check the stepping options of a call of `entry` (a key of `AUTO_METHODS`) and resolve
    `method="auto"`. Traced tolerances (under `jax.jit` of `harvest`) pass unchecked.

    **Raises:**

    `ValueError` naming the option, its value and what is valid, before anything runs.
    """
    kind = _KINDS[entry]
    if not isinstance(method, str):
        raise ValueError(f"method must be a string, one of the names in parse_method, got {method!r}")
    requested = method
    if method == "auto":
        auto = AUTO_METHODS[entry]
        if auto == "tol":
            tol = DEFAULT_TOL if tol is None else tol
            method, spp_auto, _ = method_for_tol(tol)
            steps_per_period = spp_auto if steps_per_period is None else steps_per_period
        else:
            method = auto
    if tol is not None:
        if AUTO_METHODS[entry] != "tol":
            raise ValueError(
                f"tol = {tol!r}: {entry} has no per-lane refinement to a target error (sweep has); set its "
                "accuracy with rtol and atol (adaptive) or steps_per_period (fixed-step), and read the error "
                "estimate it reports"
            )
        check_tol(tol)
    core, adaptive, spp = parse_method(method, steps_per_period)
    if kind == "fixed" and adaptive:
        raise ValueError(
            f"method must be a fixed-step method for {entry} ({_WHY[entry]}): 'auto', 'fixed-dopri8', "
            f"'fixed-tsit5', 'fixed-dopri5' or 'rk4', got {requested!r}"
        )
    if kind == "adaptive" and not adaptive:
        raise ValueError(
            f"method must be an adaptive method for {entry} ({_WHY[entry]}): 'auto', "
            f"{', '.join(repr(m) for m in ADAPTIVE_METHODS)}, got {requested!r}"
        )
    if not is_traced(rtol, atol):
        check_positive_option("rtol", rtol)
        check_positive_option("atol", atol)
    check_positive_option("dtmax_periods", dtmax_periods)
    check_positive_option("steps_per_period", spp)
    if dt_max is not None:
        check_positive_option("dt_max", dt_max)
    if max_steps is not None:
        check_int("max_steps", max_steps, minimum=1)
        max_steps = int(max_steps)
    return StepPlan(
        requested,
        method,
        core,
        adaptive,
        float(spp),
        None if tol is None else float(tol),
        rtol if is_traced(rtol) else float(rtol),
        atol if is_traced(atol) else float(atol),
        float(dtmax_periods),
        max_steps,
        None if dt_max is None else float(dt_max),
    )


#: The fields of a `Rattleback`, in order.
BODY_FIELDS = ("mass", "semi_axes", "principal_inertia", "delta", "com_offset")


@jax.jit
def _rest_eigenvalues_batch(bodies, g):
    """`rest_eigenvalues` of a batch of bodies (one jitted program: op by op, the vmap ran
    some forty small programs on every call)."""
    from ._linear import rest_eigenvalues

    return jax.vmap(lambda b: rest_eigenvalues(b, g))(bodies)


# kept in the program cache too (tracing it took ~0.6 s of every run)
_rest_eigenvalues_program = DiskCached(_rest_eigenvalues_batch, "rattlejax._sweep.body_mode_hz", "body_modes")


def body_mode_hz(leaves: dict, g: float) -> np.ndarray:
    """Fastest small-oscillation frequency (Hz) of each body at upright rest (`rest_eigenvalues`)."""
    bodies = Rattleback(*(jnp.asarray(leaves[k]) for k in BODY_FIELDS))
    lam = np.asarray(_rest_eigenvalues_program(bodies, jnp.asarray(g, jnp.float64)))
    f = np.max(np.abs(lam), axis=-1) / (2 * np.pi)
    return np.where(np.isfinite(f), f, 0.0)


def lane_step_estimate(freqs_hz, body_hz, *, t1: float, steps_per_period, dt_max: float | None, multiple: int = 1):
    """Number of fixed steps of a lane: `ceil(t1 / dt)` with
    `dt = 1 / (steps_per_period * max(f, f_body))` (and `<= dt_max` when given), where `f`
    is the base frequency and `f_body` the body's fastest rest mode, both in Hz, rounded up
    to a multiple of `multiple`.

    **Raises:**

    `ValueError` naming the count when a lane would take more than `MAX_LANE_STEPS` steps
    (before anything runs: such a count overflows, or runs for hours)."""
    f = np.maximum(np.asarray(freqs_hz, np.float64), np.asarray(body_hz, np.float64))
    with np.errstate(over="ignore", divide="ignore"):
        dt = 1.0 / (np.asarray(steps_per_period, np.float64) * f)
        if dt_max is not None:
            dt = np.minimum(dt, dt_max)
        n_float = np.ceil(t1 / dt - 1e-9)
    worst = float(np.max(n_float)) if np.size(n_float) else 0.0
    if not worst <= MAX_LANE_STEPS:
        raise ValueError(
            f"a lane would take {worst:.3g} fixed steps (t1 x steps_per_period x max(f, fastest body mode), or "
            f"t1 / dt_max), above the {MAX_LANE_STEPS:.0e} a lane can take in reasonable time: lower "
            "steps_per_period, t1 or the highest frequency, or raise dt_max"
        )
    n = n_float.astype(np.int64)
    return -(-n // multiple) * multiple


def body_batch(body):
    """`(batched, B, leaves)` of a sweep's body: whether it carries one batch axis, the number
    of bodies, and its fields as float64 arrays with a leading axis of B (checked shapes)."""
    if not isinstance(body, Rattleback):
        raise TypeError(f"body must be a rattlejax.Rattleback, got {type(body).__name__}")
    nd = np.ndim(body.mass)
    if nd > 1:
        raise ValueError(f"body may carry at most one batch axis, got mass of shape {np.shape(body.mass)}")
    shapes = {"mass": (), "semi_axes": (3,), "principal_inertia": (3,), "delta": (), "com_offset": ()}
    batch = np.shape(body.mass)
    for name, tail in shapes.items():
        s = np.shape(getattr(body, name))
        if s != batch + tail and s != tail:
            raise ValueError(f"body.{name} has shape {s}; expected {batch + tail} (batch {batch})")
    B = batch[0] if nd == 1 else 1
    leaves = {
        name: np.broadcast_to(np.asarray(getattr(body, name), np.float64), (B,) + tail).copy()
        for name, tail in shapes.items()
    }
    return (nd == 1), B, leaves


#: Highest base frequency a sweep accepts (Hz).
MAX_FREQ_HZ = 1e6

#: Names a batched body's dimension must not take (the result's own variables and coordinates).
RESERVED_DIMS = frozenset(
    {"freq", "spin", "spin_t1", "status", "failed", "num_steps", "accel_amplitude", "spin_error", "accuracy"}
)


class LaneGrid(typing.NamedTuple):
    """The checked lane grid of a sweep (`sweep_grid`): lane = body * F + frequency."""

    batched: bool  # the body carries a batch axis
    B: int  # bodies
    F: int  # frequencies
    leaves: dict  # the body's fields, leading axis B
    freqs: np.ndarray  # (F,) Hz
    amp: np.ndarray  # (F,) platform acceleration amplitude, m/s^2
    g: float
    t1: float
    window: np.ndarray  # (2,) s; (t1, t1) without a window
    y0: np.ndarray  # (B * F, 6) initial state of every lane


def sweep_grid(
    body,
    freqs_hz,
    *,
    accel_amplitude,
    displacement_amplitude,
    t1,
    y0,
    drag,
    g,
    window,
    body_dim,
    body_coords,
    below_g: bool,
) -> LaneGrid:
    """Check the lane grid of a sweep (rolling or contact lanes) and lay it out, before
    anything compiles. `below_g`: the rolling model's amplitudes must stay below g (a contact
    law's may exceed it, and must be > 0); `y0` None is the paper's upright state.

    **Raises:** `ValueError` / `TypeError` naming the argument, its value and what is valid."""
    batched, B, leaves = body_batch(body)
    check_body(body)
    freqs = as_real("freqs_hz", freqs_hz, "Hz")
    assert freqs is not None
    if freqs.ndim != 1 or freqs.size == 0:
        raise ValueError(f"freqs_hz must be a non-empty 1-D array in Hz, got shape {freqs.shape}")
    check_in_range("freqs_hz", freqs, 0.0, MAX_FREQ_HZ, "Hz", closed=(False, True))
    F = freqs.size
    check_scalar("g", g, "m/s^2")
    check_positive("g", g, "m/s^2")
    g = float(g)
    check_scalar("t1", t1, "s")
    check_positive("t1", t1, "s")
    t1 = float(t1)

    def per_frequency(name, x, unit):
        a = as_real(name, x, unit)
        assert a is not None
        if a.ndim > 1 or (a.ndim == 1 and a.size not in (1, F)):
            raise ValueError(f"{name} must be a scalar or one value per frequency, shape ({F},), got shape {a.shape}")
        return np.broadcast_to(a, freqs.shape).copy()

    if displacement_amplitude is not None:
        A0 = per_frequency("displacement_amplitude", displacement_amplitude, "m")
        (check_nonnegative if below_g else check_positive)("displacement_amplitude", A0, "m")
        amp = A0 * (2 * np.pi * freqs) ** 2
    else:
        amp = per_frequency("accel_amplitude", accel_amplitude, "m/s^2")
        check_finite("accel_amplitude", amp, "m/s^2")
        if not below_g:
            check_positive("accel_amplitude", amp, "m/s^2")
    if below_g:
        bad = ~(np.abs(amp) < g)
        if bad.any():
            i = int(np.argmax(bad))
            what = "accel_amplitude" if displacement_amplitude is None else "displacement_amplitude * (2 pi f)^2"
            check_below_g(what, amp[i], g, f" at {float(freqs[i])!r} Hz")
    if window is not None:
        w = as_real("window", window, "s")
        assert w is not None
        if w.shape != (2,) or not (0 <= w[0] < w[1] <= t1):
            raise ValueError(f"window must be (t_a, t_b) in s with 0 <= t_a < t_b <= t1 = {t1}, got {window!r}")
        window_arr = w
    else:
        window_arr = np.array([t1, t1])
    y0 = np.asarray(upright_state() if y0 is None else y0, np.float64)
    check_state(y0, batched=True)
    grid = (B, F) if batched else (F,)
    try:
        y0_lanes = np.broadcast_to(y0, grid + (6,))
    except ValueError:
        raise ValueError(f"y0 of shape {y0.shape} does not broadcast to the lane grid {grid} + (6,)") from None
    if drag is not None:
        for leaf in jax.tree_util.tree_leaves(drag):
            check_nonnegative("drag coefficients", leaf)
    if body_coords is not None:
        if not batched:
            raise ValueError("body_coords needs a batched body")
        for k, v in body_coords.items():
            if np.shape(v) != (B,):
                raise ValueError(f"body_coords[{k!r}] must have shape ({B},), got {np.shape(v)}")
    if not isinstance(body_dim, str) or not body_dim:
        raise ValueError(f"body_dim must be a non-empty string, got {body_dim!r}")
    if batched and body_dim in RESERVED_DIMS:
        raise ValueError(
            f"body_dim must not be the name of a variable or coordinate of the result, got {body_dim!r} "
            f"(reserved: {', '.join(sorted(RESERVED_DIMS))}; a body parameter such as 'delta' is fine)"
        )
    L = B * F
    return LaneGrid(
        batched, B, F, leaves, freqs, amp, g, t1, window_arr, np.asarray(y0_lanes, np.float64).reshape(L, 6)
    )
