r"""The one integration entry point: every trajectory of the package goes through `integrate`.

`simulate`, `simulate_attitude`, the harvester, sweep lanes, sensor lanes and design lanes
all call `integrate` with a vector field, an initial state and objects that say how to
step and what to record, the way `diffrax.diffeqsolve` takes its `SaveAt`, controller and
adjoint:

- the stepping: `Adaptive` (diffrax's PID controller, the reference) or `Fixed` (equal
  steps of an explicit Runge-Kutta tableau in a `lax` loop, the fast path; its tableaux are
  diffrax's, and it agrees with diffrax's `ConstantStepSize` to round-off);
- what to record: the state (or `save_fn` of it) at times `ts`, the final state always,
  running extrema of an observable (`Extrema`) and window means of another (`WindowMean`).

The outcome's `status` is an integer code of `LaneStatus`, an `equinox.Enumeration` with a
message per failure (solver failures and non-finite states alike).
"""

from __future__ import annotations

import typing
from collections.abc import Callable, Mapping

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ._lazy import LazyModule
from ._tableaux import TABLEAUX

if typing.TYPE_CHECKING:
    import diffrax
else:
    diffrax = LazyModule("diffrax")  # imported when an adaptive solve or a trace needs it

from ._dynamics import at_stages, direct_stage, field_components, prepare, stage_table, vector_field


class LaneStatus(eqx.Enumeration):
    """Outcome of one integration (one lane of a batch), with what to do about it."""

    successful = "successful"
    max_steps_reached = "the solver reached max_steps before t1: raise max_steps or loosen rtol"
    dt_min_reached = "the step size fell below its minimum: the motion is too stiff or violent (check lift-off)"
    solver_failure = "the solver failed (a diffrax failure other than max_steps or dt_min)"
    nonfinite_state = "the state became NaN or inf: the inputs drive the model out of its domain"
    not_computed = "the lane was not computed (interrupted run, or another process owns it)"


def _code(item) -> int:
    return int(item._value)


def enumeration_codes(enum) -> dict[int, tuple[str, str]]:
    """Integer code -> (name, message) of every item of an `equinox.Enumeration` (the
    `flag_values` / `flag_meanings` of the dataset variable that stores it)."""
    return {_code(item): (name, enum[item]) for name, item in enum._name_to_item.items()}


#: Integer code -> (name, message) of every `LaneStatus`, as stored in a dataset's `status`.
STATUS_CODES = enumeration_codes(LaneStatus)

#: Integer code -> message (the `status` variable's meaning).
STATUS_MEANINGS = {code: msg for code, (_, msg) in STATUS_CODES.items()}

SUCCESSFUL = _code(LaneStatus.successful)
NOT_COMPUTED = _code(LaneStatus.not_computed)


def status_code(result, finite) -> Array:
    """Integer `LaneStatus` code from a diffrax result and whether the outputs are finite."""
    R = diffrax.RESULTS
    return jnp.select(
        [result == R.successful, result == R.max_steps_reached, result == R.dt_min_reached, result == R.nonfinite],
        [
            jnp.where(finite, SUCCESSFUL, _code(LaneStatus.nonfinite_state)),
            _code(LaneStatus.max_steps_reached),
            _code(LaneStatus.dt_min_reached),
            _code(LaneStatus.nonfinite_state),
        ],
        default=_code(LaneStatus.solver_failure),
    ).astype(jnp.int32)


# ---------------------------------------------------------------------------------
# What to step with


class Adaptive(eqx.Module):
    """Adaptive steps: diffrax's PID controller (the reference path).

    **Fields:**

    - `rtol`, `atol`: tolerances.
    - `dtmax`: largest step (s); `inf` for none.
    - `solver`: a diffrax solver (default `Dopri8`).
    - `norm`: error norm for the controller (default diffrax's RMS norm).
    """

    rtol: Array = eqx.field(converter=lambda x: jnp.asarray(x, jnp.float64))
    atol: Array = eqx.field(converter=lambda x: jnp.asarray(x, jnp.float64))
    dtmax: Array = eqx.field(default=jnp.inf, converter=lambda x: jnp.asarray(x, jnp.float64))
    solver: diffrax.AbstractSolver = eqx.field(default_factory=lambda: diffrax.Dopri8())
    norm: Callable | None = eqx.field(default=None, static=True)


class Fixed(eqx.Module):
    """Equal steps of an explicit Runge-Kutta tableau in a `lax` loop (the fast path).

    **Fields:**

    - `n_steps`: number of steps over $[t_0, t_1]$ (int; a multiple of `UNROLL[method]`;
        may differ between vmapped lanes: the loop then runs `n_loop` steps and masks).
    - `method`: a key of `FIXED_METHODS`.
    - `n_loop`: loop length >= every lane's `n_steps`; pass it unbatched under `vmap`
        (a batched trip count makes vmap build a loop with a per-lane predicate, which
        measured 2x-5x slower on CPU than this masked loop). Default `n_steps`.
    """

    n_steps: Array
    method: str = eqx.field(default="dopri8", static=True)
    n_loop: Array | None = None


#: Fixed-step methods and their vector-field evaluations per step.
FIXED_METHODS = {"rk4": 4, "tsit5": 6, "dopri5": 6, "dopri8": 12}

#: Steps unrolled per loop iteration. On CPU the per-iteration cost of an XLA while loop
#: dominates a small vmapped RK step: unrolling 8 RK4 steps made a step 1.5-4x cheaper.
#: Step counts are rounded up to a multiple of this.
UNROLL = {"rk4": 8, "tsit5": 2, "dopri5": 2, "dopri8": 1}


class _Solvers(Mapping):
    """Adaptive diffrax solver classes by name (diffrax imported on first lookup)."""

    _classes = {"dopri8": "Dopri8", "tsit5": "Tsit5", "dopri5": "Dopri5"}

    def __getitem__(self, name: str):
        return getattr(diffrax, self._classes[name])

    def __iter__(self):
        return iter(self._classes)

    def __len__(self) -> int:
        return len(self._classes)


#: Adaptive diffrax solvers by name.
ADAPTIVE_SOLVERS = _Solvers()


def _tableau(name: str):
    """(c, a_lower, b) as numpy arrays for a named explicit RK method (diffrax's tableaux,
    copied in `rattlejax._tableaux`)."""
    if name == "rk4":
        c = np.array([0.5, 0.5, 1.0])
        a = (np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0]))
        b = np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6])
        return c, a, b
    if name in TABLEAUX:
        c, a, b = TABLEAUX[name]
        return np.asarray(c), tuple(np.asarray(x) for x in a), np.asarray(b)
    raise ValueError(f"unknown fixed-step method {name!r}; valid: {sorted(FIXED_METHODS)}")


# ---------------------------------------------------------------------------------
# What to record


class Extrema(eqx.Module):
    r"""Running extrema of an observable over the whole run $[t_0, t_1]$.

    `fn(t, y, args, dy)` returns a vector (`dy` is the field at `(t, y)`); component i
    is reduced with `ops[i]` (`"max"` or `"min"`). The fixed path takes it at every step
    (with `dy` the step's first stage, so it costs no extra field evaluation); the
    adaptive path at `n_points` equally spaced times from $t_0$ to $t_1$ (dense output),
    stored in an array of `n_max` points padded with $t_1$, so that a lane's extrema
    depend on its own `n_points` only.
    """

    fn: Callable = eqx.field(static=True)
    ops: tuple[str, ...] = eqx.field(static=True)
    n_points: Array = eqx.field(default=0, converter=lambda x: jnp.asarray(x, jnp.int64))
    n_max: int = eqx.field(default=0, static=True)


class WindowMean(eqx.Module):
    r"""Mean of a scalar observable `fn(t, y, args)` over the window $[t_a, t_b]$.

    The fixed path averages it over the step grid points inside the window; the
    adaptive path over `n_points` equally spaced points from $t_a$ to $t_b$ (dense
    output), stored in an array of `n_max` points and summed in order, so the mean
    depends on the lane's own `n_points` only.
    """

    fn: Callable = eqx.field(static=True)
    window: Array = eqx.field(converter=lambda x: jnp.asarray(x, jnp.float64))
    n_points: Array = eqx.field(default=0, converter=lambda x: jnp.asarray(x, jnp.int64))
    n_max: int = eqx.field(default=0, static=True)


class Outcome(eqx.Module):
    """What `integrate` returns.

    **Fields:**

    - `ts`: the save times (s); on the fixed path each requested time is moved to the
        first grid point at or after it (`t1` is always a grid point).
    - `ys`: `save_fn` of the state at `ts` (default the state), or `None` without `ts`.
    - `y1`: the state at $t_1$.
    - `extrema`: the `Extrema` reductions, or `None`.
    - `window_mean`: the `WindowMean` value (NaN where the window holds no point), or `None`.
    - `status`: integer `LaneStatus` code (`STATUS_MEANINGS`).
    - `result`: the diffrax result of an adaptive run; `None` on the fixed path, which
        calls no diffrax solver (its outcome is `status`).
    - `num_steps`, `num_rejected_steps`: steps taken and rejected.
    """

    ts: Array | None
    ys: typing.Any
    y1: Array
    extrema: Array | None
    window_mean: Array | None
    status: Array
    result: diffrax.RESULTS | None
    num_steps: Array
    num_rejected_steps: Array


def _split(y):
    return tuple(y[i] for i in range(y.shape[0]))


def _grid(ta, tb, n, n_max):
    """`n` equally spaced times from `ta` to `tb` in an array of `n_max`, padded with `tb`."""
    k = jnp.arange(n_max)
    # clamped: (tb - ta) * (n - 1) / (n - 1) can round one ulp above tb - ta
    return jnp.where(k < n, jnp.minimum(ta + (tb - ta) * k / jnp.maximum(n - 1, 1), tb), tb)


def _reduce(ops, vals):
    return jnp.stack([jnp.max(vals[:, i]) if op == "max" else jnp.min(vals[:, i]) for i, op in enumerate(ops)])


def _merge(ops, acc, new):
    return jnp.stack(
        [jnp.maximum(acc[i], new[i]) if op == "max" else jnp.minimum(acc[i], new[i]) for i, op in enumerate(ops)]
    )


def _ordered_mean(vals, n):
    """Sum of the first `n` entries in index order (so padding never changes the bits), over n."""

    def add(i, s):
        return s + jnp.where(i < n, vals[i], 0.0)

    s = jax.lax.fori_loop(0, vals.shape[0], add, jnp.zeros((), vals.dtype))
    return jnp.where(n > 0, s / jnp.maximum(n, 1), jnp.nan)


def integrate(
    y0,
    *,
    t1,
    args,
    stepping: Adaptive | Fixed,
    field: Callable = vector_field,
    t0=0.0,
    ts=None,
    save_fn: Callable | None = None,
    extrema: Extrema | None = None,
    window_mean: WindowMean | None = None,
    max_steps: int = 1_000_000,
    adjoint: diffrax.AbstractAdjoint | None = None,
) -> Outcome:
    r"""Integrate $\dot y = $ `field(t, y, args)` from `y0` at $t_0$ to $t_1$ (one lane).

    Pure and traceable: vmap it for batches, differentiate through it (`adjoint`), jit it.
    It never raises on a failed solve: the `status` says what happened.

    **Arguments:**

    - `y0`: initial state (any length; `vector_field` takes the 6-state $(\omega, \hat u)$).
    - `t1`, `t0`: final and initial time (s).
    - `args`: passed to `field` (a `Model`, or a tuple for extended fields).
    - `stepping`: `Adaptive(...)` or `Fixed(...)`.
    - `field`: the vector field (default `vector_field`).
    - `ts`: save times (s), inside $[t_0, t_1]$, non-decreasing.
    - `save_fn`: `save_fn(t, y, args)` saved instead of the state at `ts`.
    - `extrema`, `window_mean`: running reductions (see `Extrema`, `WindowMean`).
    - `max_steps`: adaptive step limit (static).
    - `adjoint`: diffrax adjoint for the adaptive path (default
        `RecursiveCheckpointAdjoint`; `diffrax.ForwardMode()` for `jax.jacfwd`).

    **Returns:**

    An `Outcome`.
    """
    t0 = jnp.asarray(t0, jnp.float64)
    t1 = jnp.asarray(t1, jnp.float64)
    if isinstance(stepping, Adaptive):
        return _integrate_adaptive(
            y0, t0, t1, args, stepping, field, ts, save_fn, extrema, window_mean, max_steps, adjoint
        )
    if isinstance(stepping, Fixed):
        return _integrate_fixed(y0, t0, t1, args, stepping, field, ts, save_fn, extrema, window_mean)
    raise TypeError(f"stepping must be rattlejax Adaptive(...) or Fixed(...), got {type(stepping).__name__}")


def _integrate_adaptive(y0, t0, t1, args, st: Adaptive, field, ts, save_fn, extrema, window_mean, max_steps, adjoint):
    subs = [diffrax.SubSaveAt(t1=True)]
    if ts is not None:
        fn = (lambda t, y, a: y) if save_fn is None else save_fn
        subs.append(diffrax.SubSaveAt(ts=jnp.asarray(ts, jnp.float64), fn=fn))
    if extrema is not None:
        t_samp = _grid(t0, t1, extrema.n_points, extrema.n_max)
        subs.append(diffrax.SubSaveAt(ts=t_samp, fn=lambda t, y, a: extrema.fn(t, y, a, field(t, y, a))))
    if window_mean is not None:
        t_win = _grid(window_mean.window[0], window_mean.window[1], window_mean.n_points, window_mean.n_max)
        subs.append(diffrax.SubSaveAt(ts=t_win, fn=window_mean.fn))
    controller = diffrax.PIDController(
        rtol=st.rtol, atol=st.atol, dtmax=st.dtmax, **({} if st.norm is None else {"norm": st.norm})
    )
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        st.solver,
        t0,
        t1,
        None,
        y0,
        args=args,
        saveat=diffrax.SaveAt(subs=subs),
        stepsize_controller=controller,
        max_steps=max_steps,
        adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint,
        throw=False,
    )
    out = list(sol.ys)
    y1 = out.pop(0)[-1]
    saved_ts, saved = (sol.ts[1], out.pop(0)) if ts is not None else (None, None)
    ext = _reduce(extrema.ops, out.pop(0)) if extrema is not None else None
    wm = _ordered_mean(out.pop(0), window_mean.n_points) if window_mean is not None else None
    finite = jnp.all(jnp.isfinite(y1))
    if saved is not None:
        finite &= jnp.all(jnp.array([jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(saved)]))
    if ext is not None:
        finite &= ~jnp.any(jnp.isnan(ext))
    return Outcome(
        ts=saved_ts,
        ys=saved,
        y1=y1,
        extrema=ext,
        window_mean=wm,
        status=status_code(sol.result, finite),
        result=sol.result,
        num_steps=jnp.asarray(sol.stats["num_steps"]).astype(jnp.int64),
        num_rejected_steps=jnp.asarray(sol.stats["num_rejected_steps"]).astype(jnp.int64),
    )


#: Fields with a component form for the fixed-step loop: field -> (prepare, components,
#: stage_table, at_stages), with `components(t, y_tuple, prepare(args), stage)` equal to
#: `_split(field(t, y, args))` to round-off, and `at_stages` the prepared arguments at the
#: stage times of one step (the excitation evaluated there once per step).
COMPONENT_FIELDS = {vector_field: (prepare, field_components, stage_table, at_stages)}


def _barrier(i, fn, *operands):
    """`fn(*operands)` behind a fusion barrier (a `lax.cond` on `i >= 0`, always true).

    XLA:CPU fuses elementwise producers into each of their consumers, duplicating them:
    an unrolled 12-stage step of the component field compiled to ~57,000 operations (264
    cosines for 12 stage times) and ran 4x slower than with each stage evaluated once.
    A conditional's branch is a separate computation, so its operands and results are
    materialised and nothing is duplicated across it. `i` (the loop counter) is not
    batched, so under `vmap` the conditional stays a conditional.
    """
    shapes = jax.eval_shape(fn, *operands)
    return jax.lax.cond(
        i >= 0, fn, lambda *_: jax.tree_util.tree_map(lambda x: jnp.zeros(x.shape, x.dtype), shapes), *operands
    )


def _integrate_fixed(y0, t0, t1, args, st: Fixed, field, ts, save_fn, extrema, window_mean):
    c, a_lower, b = _tableau(st.method)
    # the stages the solution depends on (Dopri8's last stage serves only its error estimate)
    needed = {i for i, bi in enumerate(b) if bi != 0.0}
    for si in range(len(a_lower), 0, -1):
        if si in needed:
            needed |= {j for j, aij in enumerate(a_lower[si - 1]) if aij != 0.0}
    n_steps = jnp.asarray(st.n_steps)
    dt = (t1 - t0) / n_steps
    K = UNROLL[st.method]
    ops = extrema.ops if extrema is not None else ()
    ts = None if ts is None else jnp.asarray(ts, jnp.float64)
    if window_mean is not None:
        ta, tb = window_mean.window[0], window_mean.window[1]
    y0 = jnp.asarray(y0, jnp.float64)
    offsets = (0.0,) + tuple(float(ci) for ci in c)
    component = COMPONENT_FIELDS.get(field)
    if component is not None:
        prep_fn, comp_fn, table_fn, stages_fn = component
        prepared = prep_fn(args)
        table = table_fn(prepared, dt, offsets)

    def fc(t, yc, p=None, stage=direct_stage):
        """The field at one state as a tuple; `p` the prepared arguments at `t` (component
        fields), `stage(fn, *args)` the fusion barrier (default: none)."""
        if component is None:
            return stage(lambda t, yc: _split(field(t, jnp.stack(yc), args)), t, yc)
        return tuple(jnp.asarray(x, jnp.float64) for x in comp_fn(t, yc, prepared if p is None else p, stage))

    def evaluator(i, t):
        """The field at the stage times of the step from `t`: `fs(s, yc)` for stage s, each
        evaluation behind fusion barriers."""

        def stage(fn, *a):
            return _barrier(i, fn, *a)

        ps = None if component is None else stages_fn(prepared, t, dt, offsets, table, stage)

        def fs(s, yc):
            return fc(t + offsets[s] * dt, yc, None if ps is None else ps[s], stage)

        return fs

    def record(t, yc, dyc, carry_obs):
        ext, wsum, wcnt, snap_y, snap_t = carry_obs
        y = jnp.stack(yc)
        if extrema is not None:
            ext = _merge(ops, ext, extrema.fn(t, y, args, jnp.stack(dyc)))
        if window_mean is not None:
            inwin = (t >= ta) & (t <= tb)
            wsum = wsum + jnp.where(inwin, window_mean.fn(t, y, args), 0.0)
            wcnt = wcnt + inwin
        if ts is not None:
            take = (t >= ts) & jnp.isnan(snap_t)  # first grid point at or after each save time
            snap_y = jnp.where(take[:, None], y[None, :], snap_y)
            snap_t = jnp.where(take, t, snap_t)
        return ext, wsum, wcnt, snap_y, snap_t

    def step(i, carry):
        # The state is carried as a tuple of its components and the field is evaluated on
        # components: under vmap each is a contiguous (lanes,) array, so XLA vectorises a
        # stage across the lanes. Each evaluation sits behind a fusion barrier.
        yc, obs = carry
        t = t0 + i * dt
        fs = evaluator(i, t)
        k1 = fs(0, yc)
        if extrema is not None or window_mean is not None or ts is not None:
            obs = _barrier(i, record, t, yc, k1, obs)
        ks = [k1]
        for si, ai in enumerate(a_lower, start=1):
            if si not in needed:
                ks.append(None)
                continue
            yi = yc
            for aij, kj in zip(ai, ks):
                if aij != 0.0:
                    yi = tuple(a + (dt * float(aij)) * b for a, b in zip(yi, kj))
            ks.append(fs(si, yi))
        incr = None
        for bi, ki in zip(b, ks):
            if bi != 0.0:
                term = tuple(float(bi) * x for x in ki)
                incr = term if incr is None else tuple(a + b for a, b in zip(incr, term))
        return tuple(a + dt * b for a, b in zip(yc, incr)), obs

    def block(i, carry):
        for j in range(K):
            k = i * K + j
            new = step(k, carry)
            active = k < n_steps
            carry = jax.tree_util.tree_map(lambda a, b: jnp.where(active, a, b), new, carry)
        return carry

    m = len(ops)
    init_ext = jnp.array([-jnp.inf if op == "max" else jnp.inf for op in ops]) if m else jnp.zeros(0)
    n_ts = 0 if ts is None else ts.shape[0]
    obs0 = (
        init_ext,
        jnp.zeros(()),
        jnp.zeros((), jnp.int32),
        jnp.full((n_ts,) + y0.shape, jnp.nan),
        jnp.full((n_ts,), jnp.nan),
    )
    n_loop = n_steps if st.n_loop is None else st.n_loop
    y1c, obs = jax.lax.fori_loop(0, -(-n_loop // K), block, (_split(y0), obs0))
    y1 = jnp.stack(y1c)
    ext, wsum, wcnt, snap_y, snap_t = record(t1, y1c, fc(t1, y1c) if extrema is not None else None, obs)
    finite = jnp.all(jnp.isfinite(y1))
    if extrema is not None:
        finite &= ~jnp.any(jnp.isnan(ext))
    saved = None
    if ts is not None:
        snap_y = jnp.where(jnp.isnan(snap_t)[:, None], y1[None, :], snap_y)  # at or after t1: t1
        snap_t = jnp.where(jnp.isnan(snap_t), t1, snap_t)
        saved = snap_y if save_fn is None else jax.vmap(lambda t, y: save_fn(t, y, args))(snap_t, snap_y)
    return Outcome(
        ts=snap_t if ts is not None else None,
        ys=saved,
        y1=y1,
        extrema=ext if extrema is not None else None,
        window_mean=jnp.where(wcnt > 0, wsum / jnp.maximum(wcnt, 1), jnp.nan) if window_mean is not None else None,
        status=jnp.where(finite, SUCCESSFUL, _code(LaneStatus.nonfinite_state)).astype(jnp.int32),
        result=None,
        num_steps=n_steps.astype(jnp.int64),
        num_rejected_steps=jnp.zeros((), jnp.int64),
    )


def default_dtmax(base, periods=0.1) -> float:
    """Largest adaptive step (s) for an excitation: `periods` (default a tenth) of its
    shortest period (`max_freq_hz`, else `freq_hz`), so steps cannot skip over forcing
    cycles; `inf` for a base without a frequency. Works on a batched base (the largest
    frequency)."""
    freq = getattr(base, "max_freq_hz", None)
    if freq is None:
        freq = getattr(base, "freq_hz", None)
    if freq is None:
        return float("inf")
    from jax.core import Tracer

    if any(isinstance(x, Tracer) for x in jax.tree_util.tree_leaves(freq)):  # under jit/vmap/grad
        fa = jnp.max(jnp.abs(jnp.asarray(freq, jnp.float64)))
        ok = (fa > 0) & jnp.isfinite(fa)
        return jnp.where(ok, periods / jnp.where(ok, fa, 1.0), jnp.inf)  # pyright: ignore[reportReturnType]
    f = float(np.max(np.abs(np.asarray(freq, dtype=np.float64))))
    return float("inf") if f == 0 or not np.isfinite(f) else periods / f


def lane_dtmax(base, n: int, periods=0.1):
    """Per-lane largest step (s), shape (n,), of a base whose leaves carry a leading lane axis:
    `periods` of its shortest forcing period (inf for a base with no frequency)."""
    f = getattr(base, "max_freq_hz", None)
    if f is None:
        f = getattr(base, "freq_hz", None)
    if f is None:
        return jnp.full((n,), jnp.inf)
    f = jnp.abs(jnp.asarray(f))
    if f.ndim == 0 or f.shape[0] != n:  # one frequency for all lanes (e.g. a property over every leaf)
        f = jnp.broadcast_to(jnp.max(f), (n,))
    else:
        f = f.reshape(n, -1).max(axis=1)
    return jnp.where(f > 0, periods / jnp.where(f > 0, f, 1.0), jnp.inf)
