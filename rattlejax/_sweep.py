r"""Batched sweeps: the steady spin over a grid of base frequencies and bodies.

One lane is one (body, frequency) pair. Lanes are sorted by their expected cost
(frequency drives the step count), cut into fixed-size chunks (the last one padded by
repeating its last lane, and the padding discarded), and each chunk runs as one vmapped,
jitted program, compiled once per sweep. With several devices the chunk is split over a
one-axis mesh with `jax.shard_map`, so that each device runs its own adaptive loop.
"""

from __future__ import annotations

import json
import typing
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._accuracy import (
    COARSE_RATIO,
    ENSEMBLE_SIZE,
    ESTIMATE_ORDER,
    MAX_ROUNDS,
    MAX_STEPS_PER_PERIOD,
    MET,
    MIN_RTOL,
    NOT_ESTIMATED,
    NOT_MET,
    SENSITIVE,
    UNCHECKED,
    LaneAccuracy,
    add_accuracy_variables,
    companion_stepping,
    ensemble_summary,
    estimate,
    is_sensitive,
    perturbed_states,
    refine_factor,
)
from ._batch import store as store_mod
from ._batch.runner import choose_executor, run_lanes
from ._body import Rattleback
from ._checks import (
    check_bool,
    check_int,
    check_positive,
    check_scalar,
    is_traced,
)
from ._constants import G
from ._dynamics import Model, contact_force, spin_rate
from ._excitation import Sinusoid
from ._integrate import ADAPTIVE_SOLVERS as ADAPTIVE_METHODS
from ._integrate import STATUS_MEANINGS as STATUS_MEANINGS
from ._integrate import (
    SUCCESSFUL,
    UNROLL,
    Adaptive,
    Extrema,
    Fixed,
    WindowMean,
    integrate,
)
from ._stepping import BODY_FIELDS as _BODY_FIELDS
from ._stepping import (
    MAX_LANE_STEPS,
    body_mode_hz,
    check_positive_option,
    lane_step_estimate,
    plan_stepping,
    sweep_grid,
)


class _Cfg(typing.NamedTuple):
    """Static (hashable) part of a sweep: changes here recompile."""

    method: str
    adaptive: bool
    n_stats: int
    n_window: int
    max_steps: int
    has_drag: bool
    has_window: bool
    tangent: bool = False  # carry a tangent through the estimate's companion (Lyapunov exponent)


class _Lanes(eqx.Module):
    """Per-lane inputs, leading axis = lanes."""

    body: Rattleback | None  # None when the body is shared
    freq: jax.Array
    amp: jax.Array
    y0: jax.Array
    n_steps: jax.Array  # fixed-step paths only (ignored by the adaptive path)


class _Shared(eqx.Module):
    """Inputs common to all lanes (arrays, so new values never recompile)."""

    drag: typing.Any
    g: jax.Array
    t1: jax.Array
    window: jax.Array  # (2,)
    rtol: jax.Array
    atol: jax.Array
    dtmax_periods: jax.Array
    body: Rattleback | None = None  # the one body of a single-body sweep
    dt_max: typing.Any = None  # largest step (s) of the adaptive path too (inf: none)


def _contact_stats(t, y, model, ydot):
    """Peak roll and pitch rates, normal contact force and friction demand at one state."""
    cf = contact_force(t, y, model, ydot)
    return jnp.stack([jnp.abs(y[0]), jnp.abs(y[1]), cf.normal, cf.friction_demand])


def _spin(t, y, model):
    return spin_rate(y)


#: Initial tangent of the Lyapunov estimate: a fixed unit direction with a component on
#: every state (a generic direction turns towards the fastest-growing one).
_TANGENT_RAW = (0.31, -0.52, 0.44, 0.27, -0.38, 0.47)
_TANGENT = tuple(float(x) for x in np.asarray(_TANGENT_RAW) / np.linalg.norm(_TANGENT_RAW))


def _lane(cfg: _Cfg, lane: _Lanes, shared: _Shared, n_loop):
    """One sweep lane: a dict of scalars. Traced once per static configuration (see tests).

    The lane is integrated a second time, at half its steps (adaptive: 256x looser
    tolerances and twice the largest step), for the error estimate of `rattlejax._accuracy`;
    with `cfg.tangent` that companion carries a forward-mode tangent whose growth
    (`log_growth`, the log of its norm at t1) gives the Lyapunov exponent."""
    body = lane.body if lane.body is not None else shared.body  # a single-body sweep shares it
    model = Model(body, Sinusoid(lane.amp, lane.freq), shared.drag if cfg.has_drag else None, shared.g)
    if cfg.adaptive:
        dtmax = shared.dtmax_periods / lane.freq
        if shared.dt_max is not None:
            dtmax = jnp.minimum(dtmax, shared.dt_max)
        stepping = Adaptive(shared.rtol, shared.atol, dtmax, ADAPTIVE_METHODS[cfg.method]())
    else:
        stepping = Fixed(lane.n_steps, cfg.method, n_loop)

    has_window = cfg.has_window
    # one sample grid for every lane (a batched grid costs several times the solve)
    window = WindowMean(_spin, shared.window, cfg.n_window, cfg.n_window) if has_window else None
    out = integrate(
        lane.y0,
        t1=shared.t1,
        args=model,
        stepping=stepping,
        extrema=Extrema(_contact_stats, ("max", "max", "min", "max"), cfg.n_stats, cfg.n_stats),
        window_mean=window,
        max_steps=cfg.max_steps,
    )
    stats = out.extrema
    res = dict(
        spin_t1=spin_rate(out.y1),
        spin_window=out.window_mean if has_window else jnp.nan,
        status=out.status,
        num_steps=out.num_steps,
        num_rejected_steps=out.num_rejected_steps,
        peak_w1=stats[0],
        peak_w2=stats[1],
        min_normal_force=stats[2],
        max_friction_demand=stats[3],
    )
    adjoint = None
    if cfg.tangent and cfg.adaptive:
        import diffrax

        adjoint = diffrax.ForwardMode()

    def companion(y0):
        o = integrate(
            y0,
            t1=shared.t1,
            args=model,
            stepping=companion_stepping(stepping),
            window_mean=window,
            max_steps=cfg.max_steps,
            adjoint=adjoint,
        )
        return o.y1, (o.window_mean if has_window else jnp.zeros(()))

    if cfg.tangent:
        (y1c, wc), (dy1, _) = jax.jvp(companion, (lane.y0,), (jnp.asarray(_TANGENT),))
        res["log_growth"] = jnp.log(jnp.linalg.norm(dy1))
    else:
        y1c, wc = companion(lane.y0)
        res["log_growth"] = jnp.asarray(jnp.nan)
    res["spin_t1_coarse"] = spin_rate(y1c)
    res["spin_window_coarse"] = wc if has_window else jnp.nan
    return res


def _lane_error(flat, core: str, has_window: bool) -> np.ndarray:
    """The estimate of every lane from its companion (inf where the companion blew up)."""
    fine = flat["spin_window" if has_window else "spin_t1"]
    coarse = flat["spin_window_coarse" if has_window else "spin_t1_coarse"]
    err = estimate(fine, coarse, core)
    return np.where(np.isfinite(fine) & ~np.isfinite(err), np.inf, err)


def _refine(
    flat,
    computed,
    lanes,
    cfg: _Cfg,
    shared: _Shared,
    *,
    tol,
    refine,
    has_window,
    spp,
    step_rule,
    chunk_size,
    sort_lanes,
    devices,
    progress,
    executor,
) -> LaneAccuracy:
    """Estimate every lane's error; run the lanes that miss `tol` again, with more steps
    (adaptive: tighter tolerances) and a tangent, until they meet it, turn out sensitive, or
    reach the limits of `rattlejax._accuracy`. Updates `flat` in place."""
    L = computed.size
    first_chunk = min(max(int(chunk_size), 2), max(L, 2))
    ok = computed & (flat["status"] == SUCCESSFUL)
    err = _lane_error(flat, cfg.method, has_window)
    lyap_growth = np.asarray(flat["log_growth"], np.float64).copy()
    rounds = np.zeros(L, np.int32)
    t1 = float(shared.t1)
    sens = np.zeros(L, bool)
    if tol is not None and cfg.tangent:
        sens = ok & is_sensitive(lyap_growth, tol)
    n_final = np.asarray(lanes.n_steps).copy()  # each lane's step count after refinement
    shared_r = shared
    if tol is not None and refine:
        spp_lane = np.full(L, spp)
        rtol = float(shared.rtol)
        atol = float(shared.atol)
        cfg_r = cfg._replace(tangent=True)
        # at most MAX_STEPS_PER_PERIOD, and never past the step count a lane may take
        n1 = np.maximum(np.asarray(lanes.n_steps, np.float64), 1.0)
        spp_cap = np.minimum(MAX_STEPS_PER_PERIOD, 0.99 * spp * MAX_LANE_STEPS / n1)
        for r in range(MAX_ROUNDS):
            need = ok & ~(err <= tol) & ~sens
            if cfg.adaptive:
                if rtol <= MIN_RTOL:
                    break
                f = min(float(np.max(refine_factor(err[need], tol, cfg.method), initial=1.5)) ** 8, 1e3)
                rtol, atol = max(rtol / f, MIN_RTOL), max(atol / f, MIN_RTOL * 1e-2)
                shared_r = eqx.tree_at(lambda s: (s.rtol, s.atol), shared, (jnp.asarray(rtol), jnp.asarray(atol)))
            else:
                need &= spp_lane < spp_cap
                spp_lane = np.where(need, np.minimum(spp_lane * refine_factor(err, tol, cfg.method), spp_cap), spp_lane)
                shared_r = shared
            idx = np.nonzero(need)[0]
            if idx.size == 0:
                break
            n_new = None if cfg.adaptive else step_rule(spp_lane)[idx]
            sub = _rerun(
                lanes,
                idx,
                cfg_r,
                shared_r,
                n_steps=n_new,
                min_size=min(first_chunk, 16),
                desc=f"refine {r + 1}",
                chunk_size=chunk_size,
                sort_lanes=sort_lanes,
                devices=devices,
                progress=progress,
                executor=executor,
            )
            if n_new is not None:
                n_final[idx] = n_new
            for k, v in sub.items():
                if k in flat and k != "lane":
                    flat[k][idx] = v
            rounds[idx] += 1
            ok = computed & (flat["status"] == SUCCESSFUL)
            err = _lane_error(flat, cfg.method, has_window)
            lyap_growth[idx] = np.asarray(sub["log_growth"], np.float64)
            sens[idx] = ok[idx] & is_sensitive(lyap_growth[idx], tol)
    spread = np.full(L, np.nan)
    if has_window and tol is not None:
        # a window mean of a sensitive lane: the mean over an ensemble of perturbed initial
        # states, with its standard error (block averages of one run underestimate the
        # spread of such lanes 3-30x: docs/accuracy.md)
        idx = np.nonzero(ok & sens)[0]
        if idx.size:
            mean, sem, spread[idx] = _ensemble(
                flat,
                lanes,
                idx,
                n_final,
                cfg,
                shared_r,
                chunk_size=chunk_size,
                sort_lanes=sort_lanes,
                devices=devices,
                progress=progress,
                executor=executor,
            )
            flat["spin_window"][idx] = mean
            err[idx] = sem
    err = np.where(ok, err, np.nan)
    if tol is None:
        code = np.where(ok, UNCHECKED, NOT_ESTIMATED)
    else:
        code = np.select([~ok, sens, err <= tol], [NOT_ESTIMATED, SENSITIVE, MET], default=NOT_MET)
    return LaneAccuracy(err, code.astype(np.int32), lyap_growth / t1, rounds, spread)


def _rerun(lanes, rows, cfg: _Cfg, shared, *, y0=None, n_steps=None, min_size=2, desc, **run):
    """Lanes `rows` of `lanes` run again (a row may repeat; `y0` and `n_steps`, one per row,
    replace theirs where given): padded with the last row to a size that recurs (a power of
    two up to the chunk size, at least `min_size`), so that the program is compiled once per
    sweep shape, not once per count of lanes. Returns the lane outputs of the rows.
    `run`: `chunk_size`, `sort_lanes`, `devices`, `progress`, `executor` of `run_lanes`."""
    chunk_size = run["chunk_size"]
    size = max(min(max(2, 1 << int(rows.size - 1).bit_length()), max(int(chunk_size), 2)), min_size)
    pad = np.concatenate([np.arange(rows.size), np.full(-rows.size % size, rows.size - 1)])
    sub_lanes = jax.tree_util.tree_map(lambda x: np.asarray(x)[rows[pad]], lanes)
    if y0 is not None:
        sub_lanes = eqx.tree_at(lambda ln: ln.y0, sub_lanes, np.asarray(y0)[pad])
    if n_steps is not None:
        sub_lanes = eqx.tree_at(lambda ln: ln.n_steps, sub_lanes, np.asarray(n_steps)[pad])
    n_sub = np.asarray(sub_lanes.n_steps)
    sub, _ = run_lanes(
        _lane,
        cfg,
        sub_lanes,
        shared,
        n_lanes=pad.size,
        cost=np.asarray(n_sub if not cfg.adaptive else sub_lanes.freq, np.float64),
        per_chunk=lambda j: np.asarray(n_sub[j].max()),
        desc=desc,
        **run,
    )
    return {k: v[: rows.size] for k, v in sub.items()}


def _ensemble(flat, lanes, idx, n_steps, cfg: _Cfg, shared, **run):
    """`(mean, standard error, spread)` of the window mean of lanes `idx` over an ensemble of
    `ENSEMBLE_SIZE` initial states (each lane's own and perturbed copies, `perturbed_states`),
    at each lane's final step count (adaptive: the last tolerances)."""
    K = ENSEMBLE_SIZE - 1
    rep = np.repeat(idx, K)
    sub = _rerun(
        lanes,
        rep,
        cfg._replace(tangent=False),
        shared,
        y0=perturbed_states(np.asarray(lanes.y0)[idx], idx).reshape(-1, 6),
        n_steps=np.asarray(n_steps)[rep],
        desc="ensemble",
        **run,
    )
    w = np.where(sub["status"] == SUCCESSFUL, sub["spin_window"], np.nan)
    members = np.concatenate([np.asarray(flat["spin_window"])[idx, None], w.reshape(idx.size, K)], axis=1)
    return ensemble_summary(members)


def sweep(
    body: Rattleback,
    freqs_hz,
    *,
    accel_amplitude=3.0,
    displacement_amplitude=None,
    t1: float = 10.0,
    y0=None,
    drag=None,
    g: float = G,
    window: tuple[float, float] | None = None,
    method: str = "auto",
    tol: float | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    dtmax_periods: float = 0.1,
    max_steps: int | None = None,
    steps_per_period: float | None = None,
    dt_max: float | None = None,
    stats_rate_hz: float = 400.0,
    friction_limit: float | None = None,
    chunk_size: int | None = None,
    sort_lanes: bool = True,
    devices=None,
    output=None,
    resume: bool = True,
    progress: bool = True,
    body_dim: str = "body",
    body_coords: dict | None = None,
    executor="auto",
    refine: bool = True,
    lyapunov: bool = False,
    contact=None,
):
    r"""Steady spin rate over a grid of base frequencies (and bodies), in fixed-shape chunks.

    Each lane integrates the paper's model from `y0` to `t1` on a platform accelerating as
    $a(t) = A\cos(2\pi f t)$ and reports the spin $n = -\omega\cdot\hat u$ at `t1` (the
    paper's read-out at 10 s), or averaged over `window`, beside diagnostics.

    **Arguments:**

    - `body`: a `Rattleback`, or a batch of them (leaves with one leading batch axis).
    - `freqs_hz`: 1-D array of base frequencies in Hz (> 0).
    - `accel_amplitude`: platform acceleration amplitude $A$ in m/s^2 at every
        frequency (paper: 3), scalar or one value per frequency; must be below `g`
        (with `CoulombContact`: any value > 0).
    - `displacement_amplitude`: alternatively the displacement amplitude $A_0$ in m
        ($A = A_0 (2\pi f)^2$); overrides `accel_amplitude` when given.
    - `t1`: horizon and read-out time in s (paper: 10).
    - `y0`: initial state, shape (6,) (default `upright_state()`, the paper's), or an
        array broadcastable to the lane grid `(bodies, freqs, 6)` / `(freqs, 6)`.
    - `drag`: an `AbstractDissipation` shared by all lanes (e.g. `paper_drag("cgs")`),
        or `None` for the conservative model.
    - `g`: gravity in m/s^2.
    - `window`: `(t_a, t_b)` in s: report the spin averaged over this window instead
        of at `t1` (then `spin_t1` holds the value at `t1`).
    - `method`: `"auto"` (default): the fastest method that meets `tol` (see
        `method_for_tol`: fixed-step Dopri8 at a step density set by `tol`, or the
        adaptive Dopri8 for very tight targets); `"dopri8"`, `"tsit5"`, `"dopri5"`:
        adaptive diffrax solves;
        `"rk4"`, `"fixed-tsit5"`, `"fixed-dopri5"`, `"fixed-dopri8"`: the fixed-step fast path
        (`rattlejax.integrate` with `Fixed` steps), cross-checked against diffrax with constant steps.
    - `tol`: target spin error at `t1` (rad/s) of `method="auto"`, default 1e-6.
    - `rtol`, `atol`: adaptive tolerances.
    - `dtmax_periods`: adaptive largest step as a fraction of the forcing period.
    - `max_steps`: adaptive step limit (default from the horizon and frequencies:
        `max(16 t1 f_max / dtmax_periods, 20000)`).
    - `steps_per_period`, `dt_max`: fixed-step size rule: `dt = 1/(steps_per_period *
        max(f, f_body))`, with `f_body` the body's fastest rest mode (Hz), and `dt <=
        dt_max` (s) when given (on the adaptive path too). Default steps per period:
        `DEFAULT_STEPS_PER_PERIOD`.

        These eight (`method` to `dt_max`) are the stepping options every batch function
        takes with the same names, units and defaults (`rattlejax.STEPPING_DEFAULTS`).
    - `stats_rate_hz`: adaptive path: the peak rates and contact force are sampled at
        this rate (samples per second, default 400: 10 per period at 40 Hz) on one grid
        from 0 to `t1`, and the window mean likewise over the window; the grid depends on
        this argument and the horizon only, never on the other lanes of the sweep (the
        fixed path takes them at every step). A warning says when it is below 4 samples
        per period of the highest frequency.
    - `friction_limit`: a lane whose friction demand ever exceeds this is `invalid`.
    - `chunk_size`: most lanes per compiled chunk (rounded up to a multiple of the device
        count; a sweep with fewer lanes is one chunk of its own size); default 256 (2 with
        `CoulombContact`, whose lanes run one after the other within a chunk).
    - `sort_lanes`: order lanes by expected cost (frequency) so chunks are homogeneous.
    - `devices`: number of local devices to use (default all).
    - `output`: path ending in `.nc` (written chunk by chunk, resumable) or `.csv`
        (written at the end), or `None`.
    - `resume`: with a `.nc` output, reuse finished chunks of an earlier run with the
        same arguments (an existing file from other arguments raises).
    - `progress`: show a tqdm progress bar (lanes/s); `False` for quiet.
    - `body_dim`: name of the body-batch dimension.
    - `body_coords`: extra coordinates along the body dimension, e.g. `{"delta": deltas}`.
    - `contact`: `None` or `RollingContact()` (the paper's rolling lanes, above), or
        `CoulombContact(mu, restitution)`: each lane then slips, flies and lands as in
        `simulate` (event-driven adaptive Dopri8, `rtol`, `atol`, `dtmax_periods`,
        `max_steps` (default 200,000), and `accel_amplitude` may exceed `g`; `method`,
        `steps_per_period`, `dt_max`, `stats_rate_hz`, `friction_limit`, `refine` and
        `lyapunov` do not apply and are refused), and the dataset gains the fractions of
        time rolling, slipping and in flight, impacts, first lift-off and slip times, mode
        changes of each kind and the lane's error estimate (docs/sweeps.md, "Sweeps past g").
    - `executor`: a `concurrent.futures.Executor` or `dask.distributed.Client` that runs
        the chunks (each a task; finished chunks stream into `output` in any order); the
        result is the same as without one. `None`: here, on the local devices.
        `"auto"` (default): on a multi-core CPU, a sweep of two or more chunks runs on a
        pool of local worker processes, one per core, each single-threaded (faster than
        one device per core in one process; started on first use and kept for the
        session; `RATTLEJAX_WORKERS=N` sets their number, 1 turns them off); else `None`.

    **Returns:**

    An `xarray.Dataset` with dimensions `freq` (Hz) and, for a batched body,
    `body_dim`; variables `spin` (rad/s), `spin_t1`, `status` (0 = success, see
    `STATUS_MEANINGS`, `LaneStatus`), `failed`, `num_steps`, `num_rejected_steps`, `peak_w1`,
    `peak_w2` (rad/s), `min_normal_force` (N), `max_friction_demand`, `lift_off`,
    `invalid`, `accel_amplitude` (m/s^2); body parameters as coordinates. Failed lanes
    are kept, flagged, with `spin` NaN.

    **Raises:**

    `ValueError` / `TypeError` for bad input, before anything is compiled.
    """
    from . import _io
    from ._contact_law import check_contact, is_coulomb

    check_contact(contact)
    if is_coulomb(contact):  # slip, flight and impacts: the contact lanes (rattlejax._contact_sweep)
        from ._contact_sweep import check_rolling_only, contact_sweep

        check_rolling_only(
            dict(method=method, steps_per_period=steps_per_period, dt_max=dt_max, stats_rate_hz=stats_rate_hz,
                 friction_limit=friction_limit, refine=refine, lyapunov=lyapunov)
        )  # fmt: skip
        return contact_sweep(
            body, freqs_hz, contact=contact, accel_amplitude=accel_amplitude,
            displacement_amplitude=displacement_amplitude, t1=t1, y0=y0, drag=drag, g=g, window=window, tol=tol,
            rtol=rtol, atol=atol, dtmax_periods=dtmax_periods, max_steps=max_steps,
            chunk_size=chunk_size, sort_lanes=sort_lanes, devices=devices,
            output=output, resume=resume, progress=progress, body_dim=body_dim, body_coords=body_coords,
            executor=executor,
        )  # fmt: skip
    chunk_size = 256 if chunk_size is None else chunk_size

    # ---------------- validation (eager, before any compile) ----------------
    if is_traced(body, freqs_hz, accel_amplitude, displacement_amplitude, t1, y0, drag, g, tol):
        raise TypeError(
            "sweep is a host-side function (it sorts and chunks lanes, writes files and shows progress): call it "
            "with concrete arrays, not under jax.jit, jax.vmap or jax.grad; for a traceable batch, jax.vmap "
            "rattlejax.simulate or rattlejax.integrate"
        )
    grid = sweep_grid(
        body,
        freqs_hz,
        accel_amplitude=accel_amplitude,
        displacement_amplitude=displacement_amplitude,
        t1=t1,
        y0=y0,
        drag=drag,
        g=g,
        window=window,
        body_dim=body_dim,
        body_coords=body_coords,
        below_g=True,
    )
    batched, B, F, leaves, freqs, amp = grid.batched, grid.B, grid.F, grid.leaves, grid.freqs, grid.amp
    g, t1, window_arr, y0_flat = grid.g, grid.t1, grid.window, grid.y0
    plan = plan_stepping(
        "sweep",
        method=method,
        tol=tol,
        rtol=rtol,
        atol=atol,
        dtmax_periods=dtmax_periods,
        max_steps=max_steps,
        steps_per_period=steps_per_period,
        dt_max=dt_max,
    )
    method, tol, steps_per_period = plan.method, plan.tol, plan.steps_per_period
    core, adaptive = plan.core, plan.adaptive
    check_bool("refine", refine)
    check_bool("lyapunov", lyapunov)
    check_positive_option("stats_rate_hz", stats_rate_hz)
    if friction_limit is not None:
        check_scalar("friction_limit", friction_limit)
        check_positive("friction_limit (a friction coefficient)", friction_limit)
    check_int("chunk_size", chunk_size, minimum=1)
    if devices is not None:
        check_int("devices", devices, minimum=1)
    if output is not None:
        store_mod.check_output(output)
    # ---------------- lanes ----------------
    fmax = float(freqs.max())
    L = B * F
    bi, fi = np.divmod(np.arange(L), F)
    lane_freq = freqs[fi]
    n_stats = n_window = 0
    fb = np.zeros(L)

    def steps_for(spp):
        """Fixed steps of every lane at `spp` steps per period (even: the companion takes half)."""
        return lane_step_estimate(
            lane_freq, fb, t1=t1, steps_per_period=spp, dt_max=dt_max, multiple=COARSE_RATIO * UNROLL[core]
        )

    if adaptive:
        cost = lane_freq
        n_steps_lane = np.zeros(L, np.int64)
        max_steps = plan.step_limit(t1, fmax, "sweep")
        n_stats = int(np.ceil(stats_rate_hz * t1 - 1e-9)) + 1
        if window is not None:
            n_window = int(np.ceil(stats_rate_hz * (window_arr[1] - window_arr[0]) - 1e-9)) + 2
        if stats_rate_hz < 4 * fmax:
            warnings.warn(
                f"stats_rate_hz = {stats_rate_hz:g} samples/s is below 4 per period of the highest frequency "
                f"{fmax:g} Hz: peak rates, contact force and window means are coarsely sampled; raise stats_rate_hz",
                stacklevel=2,
            )
    else:
        fb = body_mode_hz(leaves, g)[bi]
        n_steps_lane = steps_for(steps_per_period)
        cost = n_steps_lane.astype(np.float64)
        if window is not None:
            dt_lane = COARSE_RATIO * t1 / n_steps_lane  # the error estimate's companion steps
            if window_arr[1] - window_arr[0] < dt_lane.max():
                raise ValueError(
                    f"window {tuple(map(float, window_arr))} s is shorter than the fixed step "
                    f"{float(dt_lane.max()):.4g} s of the coarsest lane, so it may hold no step; "
                    "widen it, raise steps_per_period, or use an adaptive method"
                )
        max_steps = 0
    if adaptive:
        check_int("max_steps", max_steps, minimum=1)
    # one body: unbatched, so that the loop reads its constants once instead of per lane
    shared_body = B == 1
    cfg = _Cfg(core, adaptive, n_stats, n_window, int(max_steps), drag is not None, window is not None, bool(lyapunov))

    shared = _Shared(
        drag=drag,
        g=jnp.asarray(g),
        t1=jnp.asarray(t1),
        window=jnp.asarray(window_arr),
        rtol=jnp.asarray(float(rtol)),
        atol=jnp.asarray(float(atol)),
        dtmax_periods=jnp.asarray(float(dtmax_periods)),
        body=Rattleback(*(jnp.asarray(leaves[k][0]) for k in _BODY_FIELDS)) if shared_body else None,
        dt_max=jnp.asarray(np.inf if dt_max is None else float(dt_max)),
    )

    meta = dict(
        **_io.stepping_attrs(plan, max_steps),
        t1=t1,
        g=g,
        window=list(map(float, window_arr)) if window is not None else "none",
        friction_limit=float(friction_limit) if friction_limit is not None else "none",
        stats_rate_hz=float(stats_rate_hz),
        refine=int(bool(refine)),
        lyapunov=int(bool(lyapunov)),
        error_estimate=f"companion at 1/{COARSE_RATIO} of the steps, effective order {ESTIMATE_ORDER[core]}",
    )
    labels = dict(
        body_dim=body_dim,
        body_coords={k: np.asarray(v).tolist() for k, v in (body_coords or {}).items()},
        displacement_amplitude=None if displacement_amplitude is None else np.asarray(displacement_amplitude).tolist(),
    )
    key = _io.sweep_key({**meta, "labels": labels}, leaves, freqs, amp, y0_flat, drag)
    store = store_mod.ChunkStore(output, key, resume=resume) if output is not None else None
    if store is not None and store.final_ready():
        return store.load_final()

    # ---------------- run ----------------
    lanes = _Lanes(
        body=None if shared_body else Rattleback(*(leaves[k][bi] for k in _BODY_FIELDS)),
        freq=lane_freq,
        amp=amp[fi],
        y0=y0_flat,
        n_steps=n_steps_lane,
    )
    work = None if adaptive else float(n_steps_lane.sum())  # lane-steps
    executor = choose_executor(executor, L, chunk_size, devices, work)
    flat, computed = run_lanes(
        _lane,
        cfg,
        lanes,
        shared,
        n_lanes=L,
        cost=cost,
        per_chunk=lambda idx: np.asarray(n_steps_lane[idx].max()),
        chunk_size=chunk_size,
        sort_lanes=sort_lanes,
        devices=devices,
        store=store,
        progress=progress,
        desc="sweep",
        executor=executor,
    )

    try:
        # ---------------- accuracy: estimate, refine, sensitivity ----------------
        acc = _refine(
            flat,
            computed,
            lanes,
            cfg,
            shared,
            tol=None if tol is None else float(tol),
            refine=bool(refine) and (store is None or bool(computed.all())),
            has_window=window is not None,
            spp=float(steps_per_period),
            step_rule=steps_for,
            chunk_size=chunk_size,
            sort_lanes=sort_lanes,
            devices=devices,
            progress=progress,
            executor=executor,
        )
        # ---------------- assemble ----------------
        ds = _io.build_dataset(
            flat,
            computed,
            batched,
            B,
            F,
            freqs,
            amp,
            leaves,
            meta,
            friction_limit,
            window is not None,
            body_dim,
            body_coords,
            displacement_amplitude,
        )
        add_accuracy_variables(ds, acc, batched, B, F, body_dim, tol, window is not None)
        ds.attrs["sweep_key"] = key
        ds.attrs["drag"] = _io.describe(drag)
        y0_u = np.unique(y0_flat, axis=0)
        ds.attrs["initial_state"] = json.dumps(y0_u[0].tolist() if len(y0_u) == 1 else "per lane (see the call)")
        ds.attrs["solver"] = (
            f"{method}: adaptive diffrax PID, rtol {float(rtol):g}, atol {float(atol):g}"
            if adaptive
            else f"{method}: {steps_per_period:g} steps per period of max(f, fastest body mode)"
        )
        ds.attrs["computed_with"] = _io.provenance(executor, devices)
        if store is not None:
            store.finish(ds, complete=bool(computed.all()))
    except BaseException:
        if store is not None:
            store.flush()  # the finished lanes stay on disk for a rerun
        raise
    return ds
