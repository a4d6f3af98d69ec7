r"""Sweeps past g: `sweep(..., contact=CoulombContact(mu, restitution))`.

One lane is one (body, frequency) pair run through the event-driven integrator of
`rattlejax._contact` (rolling, slip, flight and impacts), by the one lane runner
(`rattlejax._batch.runner.run_lanes`), into the rolling sweep's dataset layout
(`rattlejax._io.build_dataset`) with the contact lanes' own variables added: the fractions
of time rolling, slipping and in flight (exact: accumulated step by step from the located
transition times), the impacts, the first lift-off and first slip times, the mode changes
of each kind, and the error estimate.

**The error estimate.** Each lane is integrated a second time in the same program, at
`COMPANION_RATIO` times looser tolerances and `COMPANION_DTMAX` times its largest step; the estimate of the reported spin's error is
`ERROR_FACTOR` $|n - n_c|$. A lane is *sensitive* (its trajectory is not computable to
the estimate, only its window statistics are meaningful) when the companion took another
sequence of modes (any count of mode changes of a kind differs, or the impacts), when the
companion failed where the lane did not, or when an event of the lane crossed zero almost
tangentially (its normalised crossing rate, `rattlejax._contact._event_rate`, below
`GRAZING_RATE`: a small change of the state adds or removes that mode change). The choice
of the ratio, the divisor and the threshold is measured in `benchmarks/contact_accuracy.py`
(docs/accuracy.md, "Contact lanes").

Host-side assembly and estimate; the lane function is traced once per configuration.
"""

from __future__ import annotations

import json
import typing

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _contact as C
from . import _io
from ._accuracy import MET, NOT_ESTIMATED, NOT_MET, SENSITIVE, UNCHECKED, LaneAccuracy, add_accuracy_variables
from ._batch import store as store_mod
from ._batch.runner import choose_executor, run_lanes
from ._body import Rattleback
from ._checks import (
    check_int,
    check_positive,
    check_scalar,
    is_traced,
)
from ._contact_law import CoulombContact, check_contact
from ._dynamics import Model
from ._excitation import Sinusoid
from ._integrate import NOT_COMPUTED, SUCCESSFUL, LaneStatus, _code
from ._stepping import BODY_FIELDS as _BODY_FIELDS
from ._stepping import STEPPING_DEFAULTS, check_tol, sweep_grid

#: The companion of a contact lane runs at this many times looser rtol and atol ...
COMPANION_RATIO = 16.0
#: ... and this many times the largest step. Measured (benchmarks/contact_accuracy.py,
#: docs/accuracy.md): against ratios 64 and 256, with and without the doubled step, this
#: companion never failed and flagged every hopping 2 g case and no converged 1.2 g one.
COMPANION_DTMAX = 2.0
#: spin_error = ERROR_FACTOR |spin - companion's spin|: the error of a converged contact
#: lane barely moves between rtol 1e-8 and 16x that, so the difference underestimates it (by
#: up to 3.6x on the measured cases); 8 bounds every one of them with a factor 2 to spare.
ERROR_FACTOR = 8.0
#: An event that ended a rolling or slipping phase with a normalised crossing rate
#: (`rattlejax._contact._event_rate`, 1 transversal, 0 tangent) below this makes the lane
#: sensitive (on the measured cases the smallest was 0.12).
GRAZING_RATE = 1e-3
#: A lane whose choice between rolling and slipping at a landing or a slip stop came within
#: this relative friction margin of a tie (`rattlejax._contact._decision_margin`) is
#: sensitive (on the measured cases that reached t1 the smallest was 0.008).
TIE_MARGIN = 1e-3
#: Default lanes per chunk of a contact sweep. The lanes of a chunk run one after the other
#: (`_lane.sequential`), so the chunk size only sets the unit of progress, resumable output
#: and worker processes (docs/sweeps.md, "Sweeps past g").
DEFAULT_CHUNK_SIZE = 2
#: Default adaptive step limit of a contact lane.
DEFAULT_MAX_STEPS = 200_000

#: Options of `sweep` that apply to rolling lanes only, with their defaults: a contact sweep
#: refuses any other value.
ROLLING_ONLY = {
    **{k: STEPPING_DEFAULTS[k] for k in ("method", "steps_per_period", "dt_max")},
    "stats_rate_hz": 400.0,
    "friction_limit": None,
    "refine": True,
    "lyapunov": False,
}

_STATUS = (
    _code(LaneStatus.successful),
    _code(LaneStatus.max_steps_reached),
    _code(LaneStatus.nonfinite_state),
    _code(LaneStatus.dt_min_reached),
)

#: The kinds of mode change, as `(from, to)` mode codes, in the dataset's order.
KINDS = tuple((a, b) for a in range(3) for b in range(3) if a != b)


class _Cfg(typing.NamedTuple):
    """Static part of a contact sweep (changes here recompile)."""

    max_steps: int
    has_drag: bool
    has_window: bool


class _Lanes(eqx.Module):
    body: Rattleback | None  # None when the body is shared
    freq: jax.Array
    amp: jax.Array
    y0: jax.Array  # (19,) full contact state


class _Shared(eqx.Module):
    drag: typing.Any
    g: jax.Array
    t1: jax.Array
    window: jax.Array  # (2,)
    rtol: jax.Array
    atol: jax.Array
    dtmax_periods: jax.Array
    mu: jax.Array
    restitution: jax.Array
    body: Rattleback | None = None


def _lane(cfg: _Cfg, lane: _Lanes, shared: _Shared, per_chunk):
    """One contact lane and its companion: a dict of scalars (and the (3, 3) counts of
    mode changes). Module-level, for the executors of `run_lanes`."""
    body = lane.body if lane.body is not None else shared.body
    model = Model(
        body,
        Sinusoid(lane.amp, lane.freq),
        shared.drag if cfg.has_drag else None,
        shared.g,
        contact=CoulombContact(shared.mu, shared.restitution),
    )
    t0 = jnp.zeros(())
    dtmax = shared.dtmax_periods / lane.freq
    window = shared.window if cfg.has_window else None
    ts = jnp.stack([shared.t1])

    def one(p):
        rtol, atol, dt = p
        return C.run(model, lane.y0, t0, shared.t1, ts, rtol, atol, dt, cfg.max_steps, 1, window=window)

    # the lane and then its companion: one loop body to compile, each run on its own (not
    # vmapped: see `_lane.sequential`)
    R = COMPANION_RATIO
    both = jax.lax.map(
        one,
        (
            jnp.stack([shared.rtol, shared.rtol * R]),
            jnp.stack([shared.atol, shared.atol * R]),
            jnp.stack([dtmax, dtmax * COMPANION_DTMAX]),
        ),
    )
    tr = jax.tree_util.tree_map(lambda x: x[0], both)
    trc = jax.tree_util.tree_map(lambda x: x[1], both)
    wlen = shared.window[1] - shared.window[0]

    def summary(tr):
        return dict(
            spin_t1=-jnp.dot(tr.y_end[C._W], tr.y_end[C._U]),
            spin_window=tr.window_integral / wlen if cfg.has_window else jnp.asarray(jnp.nan),
            status=jnp.asarray(_STATUS, jnp.int32)[tr.status],
            fractions=tr.mode_time / jnp.maximum(tr.t_end - t0, 1e-300),
            kinds=tr.kinds,
            impacts=tr.impacts,
        )

    main, comp = summary(tr), summary(trc)

    # a step collapse while slipping with a vanishing normal mobility: the Painleve paradox
    loc = C._local(tr.t_end, tr.y_end, model)
    s_dir = C._slip_direction(loc, shared.mu)
    mob = jnp.dot(loc.u, loc.W @ (loc.u - shared.mu * s_dir)) / jnp.dot(loc.u, loc.W @ loc.u)
    painleve = (tr.status == 3) & (tr.mode_end == C.SLIPPING) & (mob < 0.05)

    nan = jnp.asarray(jnp.nan)

    def finite_or_nan(x):
        return jnp.where(jnp.isfinite(x), x, nan)

    return dict(
        spin_t1=main["spin_t1"],
        spin_window=main["spin_window"],
        status=main["status"],
        num_steps=tr.steps,
        num_rejected_steps=tr.rejected,
        peak_w1=tr.peak_w[0],
        peak_w2=tr.peak_w[1],
        min_normal_force=finite_or_nan(tr.min_normal),
        max_friction_demand=tr.max_demand,
        t_end=tr.t_end,
        fraction_rolling=main["fractions"][C.ROLLING],
        fraction_slipping=main["fractions"][C.SLIPPING],
        fraction_flight=main["fractions"][C.FLIGHT],
        impacts=tr.impacts,
        first_lift_off=finite_or_nan(tr.first_lift_off),
        first_slip=finite_or_nan(tr.first_slip),
        mode_changes=tr.kinds,
        # grazing: the crossing rates of mode changes out of a contact phase (a touchdown's
        # rate is small at every bounce of a restitution e > 0 that dies out, and harmless)
        min_event_rate=jnp.min(tr.min_event_rate[:2]),
        min_decision_margin=tr.min_decision_margin,
        painleve=painleve,
        spin_t1_coarse=comp["spin_t1"],
        spin_window_coarse=comp["spin_window"],
        status_coarse=comp["status"],
        mode_changes_coarse=comp["kinds"],
        impacts_coarse=comp["impacts"],
        num_steps_coarse=trc.steps,
    )


#: The lane runner runs a chunk's contact lanes one after the other, not vmapped
#: (`rattlejax._batch.runner`; the measurement: docs/sweeps.md).
_lane.sequential = True  # type: ignore[attr-defined]


class ContactAccuracy(typing.NamedTuple):
    """Per-lane estimate of a contact sweep (flat lane order)."""

    error: np.ndarray  # estimated |error| of the reported spin (rad/s); NaN where none
    difference: np.ndarray  # |spin - companion's spin| (rad/s)
    sensitive: np.ndarray  # bool
    why: np.ndarray  # bit mask (ESTIMATE_FLAGS)
    code: np.ndarray  # `Accuracy` code


#: Bits of `estimate_flags`: the first two make a lane sensitive; the third leaves it
#: without a bound (spin_error inf).
ESTIMATE_FLAGS = {1: "mode_sequence", 2: "grazing_event", 4: "companion_failed"}


def lane_accuracy(flat, has_window: bool, tol) -> ContactAccuracy:
    """The estimate, sensitivity and `Accuracy` code of every contact lane (host side)."""
    key = "spin_window" if has_window else "spin_t1"
    ok = np.asarray(flat["status"]) == SUCCESSFUL
    fine = np.asarray(flat[key], np.float64)
    coarse = np.asarray(flat[key + "_coarse"], np.float64)
    with np.errstate(invalid="ignore"):
        diff = np.abs(fine - coarse)
    comp_ok = np.asarray(flat["status_coarse"]) == SUCCESSFUL
    L = ok.size
    kinds = np.asarray(flat["mode_changes"]).reshape(L, -1)
    kinds_c = np.asarray(flat["mode_changes_coarse"]).reshape(L, -1)
    seq = np.any(kinds != kinds_c, axis=1) | (np.asarray(flat["impacts"]) != np.asarray(flat["impacts_coarse"]))
    grazing = (np.asarray(flat["min_event_rate"], np.float64) < GRAZING_RATE) | (
        np.asarray(flat["min_decision_margin"], np.float64) < TIE_MARGIN
    )
    why = (seq & comp_ok) * 1 + grazing * 2 + (~comp_ok) * 4
    sens = ok & ((why & 3) > 0)
    # a companion that failed (e.g. stalled at its step limit) bounds nothing: inf, not met
    err = np.where(ok & ~sens, np.where(comp_ok, diff * ERROR_FACTOR, np.inf), np.nan)
    if tol is None:
        code = np.select([~ok, sens], [NOT_ESTIMATED, SENSITIVE], default=UNCHECKED)
    else:
        code = np.select([~ok, sens, err <= tol], [NOT_ESTIMATED, SENSITIVE, MET], default=NOT_MET)
    return ContactAccuracy(err, np.where(ok, diff, np.nan), sens, np.where(ok, why, 0), code.astype(np.int32))


def check_rolling_only(options: dict) -> None:
    """Refuse the options of rolling lanes (`ROLLING_ONLY`) set to anything but their
    defaults, naming them.

    **Raises:** `ValueError` naming every such option and what a contact sweep takes instead."""
    given = [k for k, v in options.items() if k in ROLLING_ONLY and not _same(v, ROLLING_ONLY[k])]
    if given:
        raise ValueError(
            f"{', '.join(given)} do{'es' if len(given) == 1 else ''} not apply with contact=CoulombContact: its lanes "
            "are integrated by the event-driven adaptive Dopri8 (set rtol, atol, dtmax_periods and max_steps; "
            "tol checks the error estimate, with no refinement); leave "
            + ", ".join(f"{k}={ROLLING_ONLY[k]!r}" for k in given)
        )


def _same(a, b) -> bool:
    if a is None or b is None:
        return a is b
    try:
        return bool(a == b)
    except Exception:
        return False


def contact_sweep(
    body: Rattleback,
    freqs_hz,
    *,
    contact: CoulombContact,
    accel_amplitude=3.0,
    displacement_amplitude=None,
    t1: float = 10.0,
    y0=None,
    drag=None,
    g: float = 9.81,
    window=None,
    tol=None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    dtmax_periods: float = 0.1,
    max_steps: int | None = None,
    chunk_size: int | None = None,
    sort_lanes: bool = True,
    devices=None,
    output=None,
    resume: bool = True,
    progress: bool = True,
    body_dim: str = "body",
    body_coords: dict | None = None,
    executor="auto",
):
    """`sweep` with `contact=CoulombContact(mu, restitution)` (see `sweep`); validated
    here, before anything is compiled."""
    if is_traced(body, freqs_hz, accel_amplitude, displacement_amplitude, t1, y0, drag, g, tol, contact):
        raise TypeError(
            "sweep is a host-side function: call it with concrete arrays, not under jax.jit, jax.vmap or jax.grad"
        )
    check_contact(contact)
    for name, x in (("mu", contact.mu), ("restitution", contact.restitution)):
        check_scalar(f"contact.{name}", x)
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
        below_g=False,
    )
    batched, B, F, leaves, freqs, amp = grid.batched, grid.B, grid.F, grid.leaves, grid.freqs, grid.amp
    g, t1, window_arr, y0_flat = grid.g, grid.t1, grid.window, grid.y0
    if tol is not None:
        check_tol(tol)
    for name, val in (("rtol", rtol), ("atol", atol), ("dtmax_periods", dtmax_periods)):
        check_scalar(name, val)
        check_positive(name, val)
    max_steps = DEFAULT_MAX_STEPS if max_steps is None else max_steps
    check_int("max_steps", max_steps, minimum=1)
    chunk_size = DEFAULT_CHUNK_SIZE if chunk_size is None else chunk_size
    check_int("chunk_size", chunk_size, minimum=1)
    if devices is not None:
        check_int("devices", devices, minimum=1)
    if output is not None:
        store_mod.check_output(output)
    # ---------------- lanes ----------------
    L = B * F
    bi, fi = np.divmod(np.arange(L), F)
    shared_body = B == 1
    bodies_l = Rattleback(*(jnp.asarray(leaves[k][bi]) for k in _BODY_FIELDS))
    y0_full = np.asarray(jax.vmap(C.contact_state)(jnp.asarray(y0_flat), bodies_l))
    mu, e = float(contact.mu), float(contact.restitution)
    cfg = _Cfg(int(max_steps), drag is not None, window is not None)
    shared = _Shared(
        drag=drag,
        g=jnp.asarray(g),
        t1=jnp.asarray(t1),
        window=jnp.asarray(window_arr),
        rtol=jnp.asarray(float(rtol)),
        atol=jnp.asarray(float(atol)),
        dtmax_periods=jnp.asarray(float(dtmax_periods)),
        mu=jnp.asarray(mu),
        restitution=jnp.asarray(e),
        body=Rattleback(*(jnp.asarray(leaves[k][0]) for k in _BODY_FIELDS)) if shared_body else None,
    )
    meta = dict(
        method="contact-dopri8",
        requested_method="contact-dopri8",
        contact=f"CoulombContact(mu={mu!r}, restitution={e!r})",
        mu=mu,
        restitution=e,
        tol="none" if tol is None else float(tol),
        rtol=float(rtol),
        atol=float(atol),
        t1=t1,
        g=g,
        window=list(map(float, window_arr)) if window is not None else "none",
        dtmax_periods=float(dtmax_periods),
        max_steps=int(max_steps),
        error_estimate=(
            f"{ERROR_FACTOR:g} |spin - spin of a companion at {COMPANION_RATIO:g}x looser rtol and atol and "
            f"{COMPANION_DTMAX:g}x the largest step|; "
            "sensitive where the companion's mode sequence differs, an event grazed (normalised crossing rate "
            f"below {GRAZING_RATE:g}) or the companion failed"
        ),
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

    lanes = _Lanes(
        body=None if shared_body else Rattleback(*(leaves[k][bi] for k in _BODY_FIELDS)),
        freq=freqs[fi],
        amp=amp[fi],
        y0=y0_full,
    )
    executor = choose_executor(executor, L, chunk_size, devices)
    try:
        flat, computed = run_lanes(
            _lane,
            cfg,
            lanes,
            shared,
            n_lanes=L,
            cost=amp[fi] * freqs[fi],  # faster, harder shaking: more events
            chunk_size=chunk_size,
            sort_lanes=sort_lanes,
            devices=devices,
            store=store,
            progress=progress,
            desc="contact sweep",
            executor=executor,
        )
        flat["status"] = np.where(computed, flat["status"], NOT_COMPUTED).astype(np.int32)
        acc = lane_accuracy(flat, window is not None, tol)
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
            None,
            window is not None,
            body_dim,
            body_coords,
            displacement_amplitude,
        )
        nan = np.full(L, np.nan)
        add_accuracy_variables(
            ds, LaneAccuracy(acc.error, acc.code, nan, np.zeros(L, np.int32), nan), batched, B, F, body_dim, tol
        )
        _add_contact_variables(ds, flat, computed, acc, batched, B, F, body_dim, window is not None)
        ds.attrs["sweep_key"] = key
        ds.attrs["drag"] = _io.describe(drag)
        y0_u = np.unique(y0_flat, axis=0)
        ds.attrs["initial_state"] = json.dumps(y0_u[0].tolist() if len(y0_u) == 1 else "per lane (see the call)")
        ds.attrs["solver"] = (
            f"contact-dopri8: event-driven adaptive Dopri8 (rattlejax._contact), PI controller, rtol {float(rtol):g}, "
            f"atol {float(atol):g}, largest step {float(dtmax_periods):g} period"
        )
        ds.attrs["computed_with"] = _io.provenance(executor, devices)
        ds.attrs["model"] = (
            "rigid rattleback with Coulomb contact: rolling, slipping, flight and impacts (Newton restitution, "
            "Brach's impulse law), platform a(t) = A cos(2 pi f t)"
        )
        ds.attrs["title"] = "rattlejax contact sweep: spin, slip and flight of a rattleback against base frequency"
        if store is not None:
            store.finish(ds, complete=bool(computed.all()))
    except BaseException:
        if store is not None:
            store.flush()
        raise
    return ds


def _add_contact_variables(ds, flat, computed, acc: ContactAccuracy, batched, B, F, body_dim, has_window) -> None:
    """The variables of contact lanes, and the meanings that differ from rolling lanes'."""
    shape = (B, F) if batched else (F,)
    dims = (body_dim, "freq") if batched else ("freq",)

    def put(name, values, **attrs):
        ds[name] = (dims, np.asarray(values).reshape(shape))
        ds[name].attrs.update(attrs)

    failed = np.asarray(ds["failed"].values).reshape(-1)
    for name in C.MODES.values():
        put(
            f"fraction_{name}",
            flat[f"fraction_{name}"],
            units="1",
            long_name=f"fraction of time {name if name == 'rolling' or name == 'slipping' else 'in flight'} over "
            "[0, t1] (over [0, t_end] for a failed lane), from the located transition times",
        )
    put("impacts", flat["impacts"], units="1", long_name="number of touchdowns (impacts) over the run")
    put("first_lift_off", flat["first_lift_off"], units="s", long_name="time of the first flight (NaN: none)")
    put("first_slip", flat["first_slip"], units="s", long_name="time of the first slip (NaN: none)")
    put("t_end", flat["t_end"], units="s", long_name="time the lane reached (t1, unless it failed)")
    mc = np.asarray(flat["mode_changes"]).reshape(-1, 3, 3)
    for a, b in KINDS:
        put(
            f"changes_{C.MODES[a]}_to_{C.MODES[b]}",
            mc[:, a, b],
            units="1",
            long_name=f"number of mode changes from {C.MODES[a]} to {C.MODES[b]}",
        )
    put(
        "painleve",
        computed & np.asarray(flat["painleve"], bool),
        long_name="the lane stopped in a slip whose normal mobility vanished (Painleve paradox: no consistent "
        "normal force with this mu); status dt_min_reached",
    )
    put(
        "spin_difference",
        acc.difference,
        units="rad/s",
        long_name=f"|spin - spin of the companion at {COMPANION_RATIO:g}x looser tolerances| (every successful lane, "
        "sensitive ones included: a scatter, not a bound, there)",
    )
    put(
        "min_event_rate",
        np.where(computed, flat["min_event_rate"], np.nan),
        units="1",
        long_name="smallest normalised crossing rate of a located event that ended a rolling or slipping phase, "
        "|g'| h / (range of g over the step) "
        f"(1: transversal, near 0: grazing; below {GRAZING_RATE:g} the lane is sensitive; inf: no event)",
    )
    put(
        "min_decision_margin",
        np.where(computed, flat["min_decision_margin"], np.nan),
        units="1",
        long_name="smallest relative friction margin |mu N - |F_t|| / (mu N) at a transition where the body could "
        f"stick (0: a tie between rolling and slipping; below {TIE_MARGIN:g} the lane is sensitive; inf: none)",
    )
    put(
        "estimate_flags",
        acc.why,
        long_name="bit mask: 1 the companion took another mode sequence, 2 an event grazed or a roll/slip "
        "decision came close to a tie (1 or 2: sensitive), "
        "4 the companion failed (spin_error inf: no bound)",
    )
    ds["spin_error"].attrs["long_name"] = (
        f"estimated |error| of spin: {ERROR_FACTOR:g} |spin - companion's spin|, companion at "
        f"{COMPANION_RATIO:g}x looser rtol and atol and {COMPANION_DTMAX:g}x the largest step (NaN on sensitive and failed lanes; inf where the companion "
        "failed)"
    )
    ds["sensitive"].attrs["long_name"] = (
        "the lane's mode sequence depends on its errors (see estimate_flags): its trajectory, and spin at t1, are "
        "not computable to spin_error; window statistics are what it reports"
    )
    ds["lift_off"] = (dims, np.isfinite(np.asarray(flat["first_lift_off"], np.float64)).reshape(shape))
    ds["lift_off"].attrs.update(long_name="the body left the platform (CoulombContact models the flight)")
    ds["invalid"] = (dims, failed.reshape(shape))
    ds["invalid"].attrs.update(long_name="the lane failed (see status and painleve): no valid result")
    ds["min_normal_force"].attrs["long_name"] = (
        "min normal contact force over the contact phases, at the event checks of every step (0 once it flew)"
    )
    ds["max_friction_demand"].attrs["long_name"] = (
        "max |F_t| / N of the contact (at most mu: mu once it slipped), at the event checks of every step"
    )
    for k in ("peak_w1", "peak_w2"):
        ds[k].attrs["long_name"] = ds[k].attrs.get("long_name", "").split(" over the run")[0] + " at every step's end"
    if has_window:
        ds["spin"].attrs["long_name"] = (
            "spin rate n = -w.u averaged over the window: the time integral of each step's dense output "
            "(4-point Gauss-Legendre) over the window's length"
        )
    for v in ds.variables.values():
        if v.dtype == bool:
            v.attrs.setdefault("flag_values", np.array([0, 1], np.int8))
            v.attrs.setdefault("flag_meanings", "false true")
