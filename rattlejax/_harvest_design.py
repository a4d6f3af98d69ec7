r"""Power-optimal harvester design: the geometry and load that harvest most from a measured vibration.

`design_harvester` maximises the mean electrical power $P = \phi\,c_e\langle n^2\rangle$
over the window $[t_1 - t_{avg}, t_1]$ of a harvester run on any excitation (a
`RecordedAccel` from a CSV file, `MultiTone`, `RandomVibration`, `Sinusoid`) over the
free body parameters and, unless fixed, the load coefficient $c_e$:

1. **Starts from the record's spectrum.** The strongest lines $f_k$ of the forcing over
   the optimised segment (`amplitude_spectrum`, `find_peaks`) are matched with
   `predicted_resonance_hz`: `design_for_resonance` puts the predicted resonance at
   $f_k$ and at $f_k/0.9$ (the simulated spin peak sits about 10 % below the prediction),
   with the same free parameters and constraints. Each start gets the best load of a
   log grid. The given body and jittered copies of the spectral starts fill up to
   `n_starts`.
2. **Gradient ascent through the simulation.** Every start is one lane of a vmapped,
   jitted program: the harvester's own lane (`rattlejax.harvest`'s per-lane function, one
   call of `rattlejax.integrate` with the harvester's extended field, fixed steps), its
   log power differentiated with `jax.jacfwd` (forward mode) with respect to the
   physical parameters and $\log c_e$, then chained through the constraint decoder of
   `design_for_resonance` (every iterate is buildable by construction). `optax.adam`
   on the unconstrained coordinates, the gradient of each start clipped to
   `max_grad_norm`; each start keeps its best iterate.
3. **Honest power.** The design, the same size's paper-I geometry and the resonance-only
   design at the dominant line (each with its best load on the same segment) are
   re-measured by an independent run: adaptive Dopri8 (`rattlejax.harvest`,
   rtol 1e-8) over a longer horizon or another segment of the record.

Every evaluation (starts x robustness samples, each lane with its derivative) goes through
`rattlejax.run_lanes` in chunks of `chunk_size` lanes, the last one padded: one compiled
program for the whole design, memory bounded by the chunk.

The load is parametrised as $\log c_e = \log c_{lo} + (\log c_{hi} - \log c_{lo})\,
\sigma(u)$ inside `load_bounds`. Robust designs average the power over sampled
manufacturing tolerances of the free parameters, or over several segments of the
record, and report the spread.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import math
import types
import typing
from collections.abc import Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from ._accuracy import ADAPTIVE_COARSE_TOL, COARSE_RATIO, estimate
from ._batch.runner import run_lanes
from ._body import Rattleback
from ._checks import check_state, check_window
from ._constants import G
from ._design import (
    _IDX,
    _UNITS,
    PARAMS,
    _active_from_sigmoid,
    _decode,
    _decode_batch,
    _decode_jit,
    _prepare,
    _readonly,
    _true_resonance_batch,
    _z_from_x,
    body_from_params,
    check_design,
    design_for_resonance,
    params_from_body,
)
from ._excitation import AbstractExcitation
from ._harvest import _Cfg, _check_load, _Lane, _lane, _shared, harvest
from ._integrate import UNROLL, lane_dtmax
from ._linear import rest_eigenvalues
from ._presets import PAPER_DELTA, PRESETS
from ._simulate import upright_state
from ._spectrum import amplitude_spectrum, find_peaks
from ._stepping import lane_step_estimate, plan_stepping
from ._validate import check_excitation
from ._waveforms import RecordedAccel

#: Ratios of predicted resonance to a record line tried as starts: the prediction itself,
#: and the prediction whose simulated peak (about 0.9 of it) falls on the line.
START_RATIOS = (1.0 / 0.9, 1.0)


#: Rows of `design_for_resonance`'s batched resonance (its default `n_starts`): the predicted
#: resonances of the design and the comparisons are padded to it, so they reuse its compile.
_RESONANCE_ROWS = inspect.signature(design_for_resonance).parameters["n_starts"].default


class _Shifted(AbstractExcitation):
    """`inner` seen from `offset` seconds on: $a(t) = a_{inner}(t + t_0)$ (a segment of a record)."""

    inner: AbstractExcitation
    offset: jax.Array

    def accel(self, t):
        return self.inner.accel(t + self.offset)

    def peak_accel(self):
        return self.inner.peak_accel()

    @property
    def max_freq_hz(self):
        f = getattr(self.inner, "max_freq_hz", None)
        return getattr(self.inner, "freq_hz", None) if f is None else f


def _segment(base, offset: float):
    return base if offset == 0.0 else _Shifted(base, jnp.asarray(offset, jnp.float64))


def _max_freq(base) -> float:
    f = getattr(base, "max_freq_hz", None)
    if f is None:
        f = getattr(base, "freq_hz", None)
    return float(np.max(np.abs(np.asarray(f, np.float64)))) if f is not None else 0.0


# ----------------------------------------------------------------------------------------
# Results
# ----------------------------------------------------------------------------------------


def _describe(body: Rattleback) -> str:
    a = np.asarray(body.semi_axes) * 1e3
    return (
        f"a = ({a[0]:.4g}, {a[1]:.4g}, {a[2]:.4g}) mm, delta = {float(body.delta):.4g} rad, "
        f"h = {float(body.com_offset) * 1e3:.3g} mm, M = {float(body.mass) * 1e3:.4g} g"
    )


def _uw(p) -> str:
    return "nan" if p is None or not np.isfinite(p) else f"{p * 1e6:.4g} uW"


@dataclasses.dataclass(frozen=True)
class PowerCheck:
    """An independent measurement of a harvester's power.

    **Fields:**

    - `power`: mean electrical power over `window` (W), NaN when the run failed.
    - `window`: `(start, end)` of the averaging window (s, time of the run).
    - `offset`: where in the record the run starts (s).
    - `t1`: length of the run (s).
    - `method`: how it was computed.
    - `power_error`: the estimated |error| of `power` (W), from a companion run with
        256-times looser tolerances and twice the largest step (docs/accuracy.md).
    """

    power: float
    window: tuple[float, float]
    offset: float
    t1: float
    method: str
    power_error: float = float("nan")


@dataclasses.dataclass(frozen=True, repr=False)
class HarvesterStage:
    """One stage of a harvester design (`HarvesterDesign.stages`).

    **Fields:**

    - `body`: the `Rattleback`; `load`: $c_e$ (N m s); `power`: mean power over the
        optimised window (W, the fixed-step path of the design); `predicted_hz`: its
        `predicted_resonance_hz` (Hz); `origin`: where the stage's start came from.
    """

    body: Rattleback
    load: float
    power: float
    predicted_hz: float
    origin: str

    def __repr__(self) -> str:
        return (
            f"HarvesterStage({self.origin}: {_uw(self.power)} at c_e = {self.load:.3g} N m s, predicted resonance "
            f"{self.predicted_hz:.5g} Hz; {_describe(self.body)})"
        )


@dataclasses.dataclass(frozen=True, repr=False)
class HarvesterComparison:
    """A reference harvester on the same record, with its best load (`HarvesterDesign.comparisons`).

    **Fields:**

    - `name`: `"paper-I"` (paper-I's proportions, delta and centre of mass at the design's
        length $a_1$ and mass, or with `constraints.density` its density) or `"resonance"` (`design_for_resonance` at the record's dominant
        line, same free parameters and constraints).
    - `description`: a sentence saying what it is.
    - `body`, `load` (N m s, best on a log grid, as `optimal_load`), `power` (W, the
        optimised window), `predicted_hz` (Hz).
    - `remeasured`: its `PowerCheck`, by the same independent run as the design's.
    - `gain`, `remeasured_gain`: the design's power over this one's, on the optimised
        window and re-measured.
    """

    name: str
    description: str
    body: Rattleback
    load: float
    power: float
    predicted_hz: float
    remeasured: PowerCheck
    gain: float
    remeasured_gain: float

    @property
    def remeasured_power(self) -> float:
        return self.remeasured.power

    def __repr__(self) -> str:
        return (
            f"HarvesterComparison({self.name}: {_uw(self.power)}, re-measured {_uw(self.remeasured_power)} at "
            f"c_e = {self.load:.3g} N m s; design gain x{self.remeasured_gain:.3g} re-measured)"
        )


@dataclasses.dataclass(frozen=True, repr=False)
class HarvesterDesign:
    r"""Result of `design_harvester`: a buildable body, its load and its power, measured twice.

    **Fields:**

    - `body`: the designed `Rattleback` (the final stage, `stages["power"].body`).
    - `load`: load coefficient $c_e$ (N m s); the given one when the load was fixed.
    - `load_fraction`: $\phi$, the share of $c_e n^2$ reaching the electrical load.
    - `power`: mean electrical power over `window` on the optimised segment (W), by the
        design's own fixed-step run: what `rattlejax.harvest(body, base, load=load, t1=t1,
        t_avg=t_avg, method=method, steps_per_period=steps_per_period)` returns for the
        segment starting at `offset`.
    - `objective`: the maximised quantity: `power`, or its mean over the robustness
        samples (W).
    - `window`: `(t1 - t_avg, t1)` (s), the averaging window (output comes in bursts:
        a power means little without its window).
    - `offset`: start of the optimised segment in the record (s).
    - `remeasured`: a `PowerCheck`: the independent run (adaptive Dopri8 over a longer
        horizon or another segment); `remeasured_power` is its power (W).
    - `gradient`: d objective / d parameter at the design for every free parameter
        (W per its unit, SI) and for `"load"` (W per N m s).
    - `predicted_hz`: `predicted_resonance_hz` of the design (Hz).
    - `lines_hz`, `lines_accel`: the strongest lines of the forcing over the optimised
        segment (Hz, m/s^2 amplitude), strongest first.
    - `stages`: read-only mapping `{"spectrum": ..., "power": ...}` of `HarvesterStage`:
        the start the design grew from (spectral line or given body, with its grid-best
        load) and the gradient-optimised design.
    - `comparisons`: read-only mapping name -> `HarvesterComparison` (`"paper-I"`,
        `"resonance"`); empty with `compare=False`.
    - `history`: a tuple of dicts, one per evaluation of the chosen start: every gradient
        iteration (`objective` and `power` in W, `load` in N m s, `params`, `grad_norm` of
        the log objective, `step_scale`, `polish=False`), then the loads tried by the final
        load polish (`polish=True`, `params` None).
    - `histories`: objective of every start at every iteration (W), shape (n_starts, steps + 1).
    - `starts`: a tuple of dicts, one per start: `origin`, `load`, `start_power`,
        `final_power` (W) and `params`.
    - `robustness`: `None`, or a dict with `kind` (`"tolerances"` and/or `"segments"`),
        `samples` (each one's segment `offset` in s and parameter change `dx`, SI units;
        the first is the nominal design) and the spread of the design's power over them
        (`mean`, `std`, `min`, `max`, `powers`, W), with the same spread for the
        comparisons under `comparisons`.
    - `report`: settings and checks: `violated_constraints`, `active_constraints`,
        `params`, `free`, `method`, `steps_per_period`, `load_bounds`, `t1`, `t_avg`.
    """

    body: Rattleback
    load: float
    load_fraction: float
    power: float
    objective: float
    window: tuple[float, float]
    offset: float
    remeasured: PowerCheck
    gradient: Mapping[str, float]
    predicted_hz: float
    lines_hz: np.ndarray
    lines_accel: np.ndarray
    stages: Mapping[str, HarvesterStage]
    comparisons: Mapping[str, HarvesterComparison]
    history: tuple
    histories: np.ndarray
    starts: tuple
    robustness: Mapping | None
    report: Mapping

    @property
    def remeasured_power(self) -> float:
        """Power of the independent run (W)."""
        return self.remeasured.power

    @property
    def stage(self) -> str:
        """The stage `.body` comes from: always `"power"`."""
        return "power"

    def summary(self) -> str:
        """The design's power with its windows, each stage, and the comparisons."""
        w, r = self.window, self.remeasured
        lines = [
            f"HarvesterDesign: {_uw(self.power)} at c_e = {self.load:.3g} N m s over [{w[0]:.4g}, {w[1]:.4g}] s "
            f"(segment from {self.offset:.4g} s, {self.report['method']}); re-measured {_uw(r.power)} over "
            f"[{r.window[0]:.4g}, {r.window[1]:.4g}] s from {r.offset:.4g} s ({r.method}); "
            f".body is stages['power']: predicted resonance {self.predicted_hz:.5g} Hz",
        ]
        for name, s in self.stages.items():
            mark = "*" if name == "power" else " "
            lines.append(
                f"{mark} {name:8s}  {_uw(s.power)} at c_e = {s.load:.3g} N m s, predicted resonance "
                f"{s.predicted_hz:.5g} Hz ({s.origin}); {_describe(s.body)}"
            )
        for name, c in self.comparisons.items():
            lines.append(
                f"  vs {name}: {_uw(c.power)}, re-measured {_uw(c.remeasured_power)} at c_e = {c.load:.3g} "
                f"N m s: gain x{c.gain:.3g}, re-measured x{c.remeasured_gain:.3g} ({c.description})"
            )
        if self.robustness is not None:
            rb = self.robustness
            lines.append(
                f"  robustness ({rb['kind']}, {len(rb['powers'])} samples): mean {_uw(rb['mean'])}, "
                f"min {_uw(rb['min'])}, max {_uw(rb['max'])}"
            )
        return "\n".join(lines)

    def __repr__(self) -> str:
        return self.summary()


# ----------------------------------------------------------------------------------------
# The compiled pieces
# ----------------------------------------------------------------------------------------


class _Problem(eqx.Module):
    """What every design lane shares and reads by value (traced: new values never recompile)."""

    base: AbstractExcitation
    density: jax.Array  # kg/m^3, NaN when the mass is given
    load_fraction: jax.Array
    drag: object
    y0: jax.Array
    t1: jax.Array
    t_avg: jax.Array
    g: jax.Array


def _row_power(x, log_c, offset, n_steps, n_loop, prob, *, cfg, inertia, density_mode):
    """Power (W) of one lane: `rattlejax.harvest`'s lane for the body of parameters `x` on the
    segment of the record from `offset` on, with load `exp(log_c)`."""
    if density_mode:
        x = x.at[_IDX["mass"]].set(prob.density * (4.0 / 3.0) * jnp.pi * x[0] * x[1] * x[3])
    body = body_from_params(x, inertia)
    lane = _Lane(_Shifted(prob.base, offset), jnp.exp(log_c), prob.load_fraction, jnp.asarray(jnp.inf), n_steps)
    shared = _shared(body, prob.drag, prob.y0, prob.t1, prob.t_avg, 1e-8, 1e-10, prob.g)
    return _lane(cfg, lane, shared, n_loop)["power"]


class _DesignCfg(typing.NamedTuple):
    """Static part of the design lanes (the compile key of their chunk program)."""

    harvest: _Cfg
    moved: tuple[int, ...]  # indices in `PARAMS` of the free parameters
    inertia: str
    density_mode: bool


class _DesignLane(eqx.Module):
    """One design lane (one start on one robustness sample): parameters, log load, segment, steps."""

    x: jax.Array  # (9,) in the order of `PARAMS`
    log_c: jax.Array
    offset: jax.Array  # s
    n_steps: jax.Array


def _design_lane(cfg: _DesignCfg, lane: _DesignLane, prob: _Problem, n_loop) -> dict:
    """One lane for `run_lanes`: its power (W) and the forward-mode derivative with respect to
    `x[moved]` and `log c_e` (`jac`, length `len(moved) + 1`)."""
    moved_idx = jnp.asarray(cfg.moved)

    def f(v):
        p = _row_power(
            lane.x.at[moved_idx].set(v[:-1]),
            v[-1],
            lane.offset,
            lane.n_steps,
            n_loop,
            prob,
            cfg=cfg.harvest,
            inertia=cfg.inertia,
            density_mode=cfg.density_mode,
        )
        return p, p

    jac, val = jax.jacfwd(f, has_aux=True)(jnp.concatenate([lane.x[moved_idx], lane.log_c[None]]))
    return dict(power=val, jac=jac)


@functools.partial(jax.jit, static_argnames=("free", "density_mode"))
def _decode_jacobian_batch(z, base, free, cons, density_mode):
    """d x / d z of the constraint decoder for every start, shape (S, 9, n_free)."""
    return jax.vmap(jax.jacfwd(lambda zz: _decode(zz, base, free, cons, density_mode)[0]))(z)


@functools.partial(jax.jit, static_argnames=("inertia",))
def _body_mode_hz(xs, g, inertia):
    """Fastest small-oscillation frequency at upright rest (Hz) of each parameter vector."""
    lam = jax.vmap(lambda x: rest_eigenvalues(body_from_params(x, inertia), g))(xs)
    f = jnp.max(jnp.abs(lam), axis=-1) / (2 * jnp.pi)
    return jnp.where(jnp.isfinite(f), f, 0.0)


# ----------------------------------------------------------------------------------------
# The design
# ----------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class _Settings:
    base: AbstractExcitation
    cfg: _Cfg
    method: str  # the `method=` name `harvest` takes
    core: str
    spp: float
    t1: float
    t_avg: float
    offset: float
    load_fraction: float
    drag: object
    g: float
    f_forcing: float  # Hz, as `harvest` derives its fixed-step counts
    dt_max: float | None = None  # largest fixed step (s)


def _steps(s: _Settings, xs, inertia) -> np.ndarray:
    """Fixed-step counts, per parameter vector, exactly as `rattlejax.harvest` chooses them."""
    f_body = np.asarray(_body_mode_hz(jnp.asarray(xs), jnp.asarray(s.g), inertia))
    return lane_step_estimate(
        np.full(len(f_body), s.f_forcing),
        f_body,
        t1=s.t1,
        steps_per_period=s.spp,
        dt_max=s.dt_max,
        multiple=UNROLL[s.core],
    ).astype(np.int64)


def _grid_powers(s: _Settings, body, loads, offset=None) -> np.ndarray:
    """Power (W) of `body` for every load of `loads` on the optimised segment (fixed-step `harvest`)."""
    base = _segment(s.base, s.offset if offset is None else offset)
    res = harvest(
        body,
        base,
        load=np.asarray(loads, np.float64),
        t1=s.t1,
        t_avg=s.t_avg,
        load_fraction=s.load_fraction,
        drag=s.drag,
        method=s.method,
        steps_per_period=s.spp,
        dt_max=s.dt_max,
        g=s.g,
    )
    return np.asarray(res.power, np.float64)


def _search_load(s: _Settings, body, bounds, n_grid: int, n_refine: int) -> tuple[float, float]:
    """Best load (N m s) and its power (W) on a log grid refined around its best point, as `optimal_load`."""
    lo, hi = bounds
    grid = np.geomspace(lo, hi, n_grid)
    L, P = [], []
    for _ in range(n_refine + 1):
        L.append(grid)
        P.append(_grid_powers(s, body, grid))
        Ls, Ps = np.concatenate(L), np.concatenate(P)
        if not np.any(np.isfinite(Ps)):
            return float("nan"), float("nan")
        k = int(np.nanargmax(Ps))
        order = np.argsort(Ls)
        j = int(np.searchsorted(Ls[order], Ls[k]))
        a, b = Ls[order][max(j - 1, 0)], Ls[order][min(j + 1, Ls.size - 1)]
        grid = np.geomspace(a, b, n_grid + 2)[1:-1]
    return float(Ls[k]), float(Ps[k])


def _remeasure(s: _Settings, body, load, rm: dict) -> PowerCheck:
    base = _segment(s.base, rm["offset"])

    def run(loosen: float):
        return harvest(
            body,
            base,
            load=load,
            t1=rm["t1"],
            t_avg=rm["t_avg"],
            load_fraction=s.load_fraction,
            drag=s.drag,
            method="dopri8",
            rtol=rm["rtol"] * loosen,
            atol=rm["rtol"] * 1e-2 * loosen,
            g=s.g,
            dtmax_periods=0.1 * (COARSE_RATIO if loosen > 1 else 1),
        )

    power = float(run(1.0).power)
    companion = float(run(ADAPTIVE_COARSE_TOL).power)
    return PowerCheck(
        power,
        (rm["t1"] - rm["t_avg"], rm["t1"]),
        rm["offset"],
        rm["t1"],
        f"rattlejax.harvest dopri8 rtol={rm['rtol']:g}",
        float(estimate(power, companion, "dopri8")),
    )


def _record_lines(base, t0: float, t1: float, n_lines: int):
    """The strongest lines of the forcing over [t0, t0 + t1] (Hz, amplitude m/s^2)."""
    fmax = max(_max_freq(base), 1.0 / t1)
    n = int(min(max(2 ** math.ceil(math.log2(max(20.0 * fmax * t1, 64))), 64), 2**18))
    ts = np.arange(n) * (t1 / n)
    a = jax.jit(jax.vmap(base.accel))(jnp.asarray(t0 + ts))
    spec = amplitude_spectrum(ts, a, window="hann", pad_factor=4)
    pk = find_peaks(spec, n_lines, min_rel_height=0.05, fmin_hz=1.5 / t1)
    return np.asarray(pk.freqs_hz, np.float64), np.asarray(pk.amplitude, np.float64)


def _paper_geometry(x: np.ndarray, density: float | None) -> Rattleback:
    """Paper-I's proportions, delta and centre of mass at the length a1 of parameters `x`: a
    homogeneous solid of the mass of `x`, or, with a `density` (the design's mass follows its
    volume), of that density, so that the comparison is made of the same material."""
    ref = PRESETS["paper-I"]
    a = np.asarray(ref.semi_axes) * (x[_IDX["a1"]] / float(ref.semi_axes[0]))
    mass = x[_IDX["mass"]] if density is None else density * 4.0 / 3.0 * math.pi * np.prod(a)
    return Rattleback.solid_ellipsoid(float(mass), a, PAPER_DELTA, 0.0)


def _check_segment(base, offset, t1, what):
    if isinstance(base, RecordedAccel) and not base.periodic:
        dur = float(base.duration)
        if offset + t1 > dur * (1 + 1e-9):
            raise ValueError(
                f"{what} [{offset:g}, {offset + t1:g}] s runs past the end of the record ({dur:g} s; the platform rests "
                "after it): shorten t1, move the offset, or build the record with periodic=True"
            )


def design_harvester(
    base: AbstractExcitation,
    init: Rattleback | None = None,
    *,
    free: Sequence[str] | str = ("a2", "a3", "delta"),
    fixed: Sequence[str] | dict | None = None,
    constraints=None,
    load: float | None = None,
    load_bounds: tuple[float, float] = (1e-9, 1e-4),
    load_fraction: float = 1.0,
    t1: float,
    t_avg: float,
    offset: float = 0.0,
    drag=None,
    n_starts: int = 8,
    n_lines: int = 2,
    steps: int = 30,
    learning_rate: float = 0.05,
    max_grad_norm: float = 10.0,
    polish_rounds: int = 3,
    n_grid: int = 11,
    method: str = "auto",
    tol: float | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    dtmax_periods: float = 0.1,
    max_steps: int | None = None,
    steps_per_period: float | None = None,
    dt_max: float | None = None,
    tolerances: Mapping[str, float] | None = None,
    n_samples: int = 8,
    segments: Sequence[float] | None = None,
    remeasure: Mapping | None = None,
    compare: bool = True,
    chunk_size: int = 32,
    seed: int = 0,
    g: float = G,
) -> HarvesterDesign:
    r"""Design the harvester that delivers most power on a given vibration: geometry and load.

    Maximises the mean electrical power $P = \phi\,c_e\langle n^2\rangle$ over
    $[t_1 - t_{avg}, t_1]$ of a run from `upright_state()` on `base` (the segment of the
    record from `offset` on) over the `free` body parameters and the load $c_e$, under the
    buildability constraints of `design_for_resonance` (boxes, stable upright rest,
    consistent inertia; held for every iterate by reparametrisation). Parameters not
    free keep `init`'s values: the size (length $a_1$, mass) stays fixed unless freed,
    since power grows with size. See the module docstring for the method.

    **Arguments:**

    - `base`: the platform excitation: `RecordedAccel`, `MultiTone`, `RandomVibration`,
        `Sinusoid`, `PeriodicWave` (m/s^2, peak below g).
    - `init`: the starting body, which also supplies the fixed parameters (default the
        `paper-I` preset).
    - `free`, `fixed`, `constraints`: as in `design_for_resonance` (`free` names among
        `a1, a2, a3, delta, h, mass`, and `k1, k2, k3` for `inertia="free"`).
    - `load`: a fixed load coefficient $c_e$ (N m s), or `None` to co-optimise it.
    - `load_bounds`: `(lo, hi)` of the co-optimised load (N m s), 0 < lo < hi.
    - `load_fraction`: $\phi = R_L/(R_L+R_c)$ in [0, 1].
    - `t1`: length of the optimised run (s); `t_avg`: its averaging window (s),
        $0 < t_{avg} \le t_1$. The power of a rattleback harvester is not steady: a
        window in the first seconds can reward a transient that dies later (the
        re-measurement shows it); 10 to 20 s runs gave designs that keep their power.
        Gradients of longer runs grow, and the power has cliffs (a step across one loses
        almost all of it): hence the clipping and the per-start step control.
    - `offset`: start of the optimised segment in the record (s, >= 0).
    - `drag`: other dissipation (e.g. `paper_drag()`), default none.
    - `n_starts`: number of starts, vmapped (>= 1).
    - `n_lines`: strongest record lines used for starts (>= 1).
    - `steps`: gradient iterations (>= 0); `learning_rate`: adam rate on the unconstrained
        coordinates; `max_grad_norm`: per-start clip of the log-power gradient.
    - `polish_rounds`: rounds of the final load polish of the chosen design (geometry
        fixed; `S` loads per round through the same compiled program, the next centre where
        $\partial P/\partial\log c_e$ changes sign); 0 for none.
    - `n_grid`: loads of the log grid that gives every start (and every comparison) its
        load (>= 3; the comparisons refine it twice, as `optimal_load`).
    - `method`, `tol`, `rtol`, `atol`, `dtmax_periods`, `max_steps`, `steps_per_period`,
        `dt_max`: the stepping options every batch function takes (as in `harvest`). The
        design runs a fixed-step method (`"auto"` = `"fixed-dopri8"`, or `"fixed-tsit5"`,
        `"fixed-dopri5"`, `"rk4"`: its gradients go through the fixed-step loop), at
        `steps_per_period` and under `dt_max`; the adaptive options do not apply to it
        (the re-measurement's tolerance is `remeasure["rtol"]`), and `tol` is refused.
    - `tolerances`: robustness to manufacturing: `{name: half-width}` of free parameters
        (SI units, e.g. `{"a2": 1e-4, "delta": math.radians(0.5)}`); the objective is the
        mean power over `n_samples` bodies (the nominal one and `n_samples - 1` drawn
        uniformly within the tolerances, from `seed`).
    - `segments`: robustness to the record: offsets (s) of segments whose mean power is
        maximised (the first is the nominal one; replaces `offset`).
    - `remeasure`: the independent run, a dict with `t1`, `t_avg`, `offset` (s) and `rtol`;
        default a run of $\max(5 t_1, 60\,\mathrm{s})$ averaged over its last two thirds
        (for 60 s the window [20, 60] s of `rattlejax harvest`), from the same offset,
        `rtol = 1e-8`; a `t1` given alone is also averaged over its last two thirds.
    - `compare`: also compute and re-measure the comparisons.
    - `chunk_size`: lanes per compiled chunk (>= 1). One evaluation runs `n_starts`
        x (robustness samples) lanes, each with its forward-mode derivative, through
        `rattlejax.run_lanes` in chunks of this many (the last padded; split over the
        local devices): one compiled program for the whole design, whatever the number of
        starts, tolerance draws and segments, and memory bounded by the chunk; the time per
        iteration grows linearly with the lanes.
    - `seed`: seeds the jittered starts and the tolerance samples.
    - `g`: gravity (m/s^2).

    **Returns:**

    A `HarvesterDesign` (frozen): `.body`, `.load` (N m s), `.power` (W) with `.window`,
    `.remeasured_power`, `.comparisons`, `.stages`, `.history`, `.gradient`.

    **Raises:**

    `ValueError` for invalid input, before anything compiles: a bad excitation (peak at
    or above g), times, load or bounds, an adaptive `method`, a segment past the end of a
    non-periodic record, tolerances of parameters that are not free; and when no start
    gives a finite power.
    """
    # ---- validation (nothing compiles before it passes)
    check_excitation(base, g=g)
    check_window(t1, t_avg)
    t1, t_avg = float(t1), float(t_avg)
    _, cons, free, xbase = _prepare(1.0, init, free, fixed, constraints)
    init = PRESETS["paper-I"] if init is None else init
    density_mode = cons.density is not None
    if np.shape(load_bounds) != (2,):
        raise ValueError(f"load_bounds must be (lo, hi) in N m s with 0 < lo < hi, got {load_bounds!r}")
    lo, hi = (float(v) for v in load_bounds)
    if not (0 < lo < hi and math.isfinite(hi)):
        raise ValueError(f"load_bounds must satisfy 0 < lo < hi (N m s), got {load_bounds!r}")
    if load is not None:
        _check_load(load, load_fraction)
        if np.ndim(load) != 0 or not float(load) > 0:
            raise ValueError(f"load must be one number > 0 N m s (or None to co-optimise it), got {load!r}")
        load = float(load)
    _check_load(0.0, load_fraction)
    for name, v, low in (
        ("n_starts", n_starts, 1),
        ("n_lines", n_lines, 1),
        ("steps", steps, 0),
        ("n_grid", n_grid, 3),
        ("n_samples", n_samples, 1),
        ("polish_rounds", polish_rounds, 0),
        ("chunk_size", chunk_size, 1),
    ):
        if not (isinstance(v, int) and not isinstance(v, bool) and v >= low):
            raise ValueError(f"{name} must be an int >= {low}, got {v!r}")
    for name, v in (("learning_rate", learning_rate), ("max_grad_norm", max_grad_norm)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be > 0, got {v!r}")
    plan = plan_stepping(
        "design_harvester",
        method=method,
        tol=tol,
        rtol=rtol,
        atol=atol,
        dtmax_periods=dtmax_periods,
        max_steps=max_steps,
        steps_per_period=steps_per_period,
        dt_max=dt_max,
    )
    core, spp, method = plan.core, plan.steps_per_period, plan.method
    if segments is not None:
        seg = np.atleast_1d(np.asarray(segments, np.float64))
        if seg.ndim != 1 or seg.size == 0 or not np.all(np.isfinite(seg) & (seg >= 0)):
            raise ValueError(f"segments must be a non-empty list of offsets >= 0 s, got {segments!r}")
        offset = float(seg[0])
    else:
        seg = None
        if not (math.isfinite(offset) and offset >= 0):
            raise ValueError(f"offset must be >= 0 s, got {offset!r}")
        offset = float(offset)
    for o in [offset] if seg is None else seg:
        _check_segment(base, float(o), t1, "the optimised segment")
    tol_dx = {}
    if tolerances is not None:
        for k, v in dict(tolerances).items():
            n = {"com_offset": "h"}.get(k, k)
            if n not in free:
                raise ValueError(f"tolerances names {k!r}, which is not free (free: {', '.join(free)})")
            if not (math.isfinite(float(v)) and float(v) >= 0):
                raise ValueError(f"tolerances[{k!r}] must be >= 0 (a half-width in SI units), got {v!r}")
            tol_dx[n] = float(v)
    rm = dict(t1=max(5 * t1, 60.0), t_avg=2 * max(5 * t1, 60.0) / 3, offset=offset, rtol=1e-8)
    if remeasure is not None:
        unknown = set(remeasure) - set(rm)
        if unknown:
            raise ValueError(f"remeasure takes the keys t1, t_avg, offset, rtol; got {sorted(unknown)}")
        rm.update({k: float(v) for k, v in remeasure.items()})
        if "t1" in remeasure and "t_avg" not in remeasure:
            rm["t_avg"] = 2 * rm["t1"] / 3
    check_window(rm["t1"], rm["t_avg"])
    if not (rm["offset"] >= 0 and 0 < rm["rtol"] < 1):
        raise ValueError(f"remeasure offset must be >= 0 s and rtol in (0, 1), got {remeasure!r}")
    _check_segment(base, rm["offset"], rm["t1"], "the re-measured segment")
    y0 = upright_state()
    check_state(y0)

    # ---- problem set-up
    f_forcing = float(np.asarray(0.1 / lane_dtmax(jax.tree_util.tree_map(lambda x: jnp.asarray(x)[None], base), 1))[0])
    s = _Settings(
        base,
        _Cfg(f"fixed-{core}", 1, drag is not None),
        method,
        core,
        float(spp),
        t1,
        t_avg,
        offset,
        float(load_fraction),
        drag,
        float(g),
        f_forcing,
        plan.dt_max,
    )
    ca = cons.arrays()
    gj = jnp.asarray(float(g))
    rng = np.random.default_rng(seed)
    if tol_dx:
        dx = np.zeros((n_samples, 9))
        for n, v in tol_dx.items():
            dx[1:, _IDX[n]] = rng.uniform(-v, v, n_samples - 1)
    else:
        dx = np.zeros((1, 9))
    offs = np.array([offset]) if seg is None else seg
    # samples: every tolerance draw on every segment (row 0: the nominal body on the nominal segment)
    K = dx.shape[0] * offs.size
    dxs = np.repeat(dx, offs.size, axis=0)
    ofs = np.tile(offs, dx.shape[0])
    prob = _Problem(
        base,
        jnp.asarray(np.nan if cons.density is None else cons.density),
        jnp.asarray(float(load_fraction)),
        drag,
        y0,
        jnp.asarray(t1),
        jnp.asarray(t_avg),
        gj,
    )
    # With a density the mass follows the semi-axes inside the lane, so their derivatives include it.
    dcfg = _DesignCfg(s.cfg, tuple(_IDX[n] for n in free), cons.inertia, density_mode)
    m = len(dcfg.moved)
    # Every evaluation runs its lanes (rows x samples) through `run_lanes` in chunks of `C` lanes,
    # the last padded: one compiled program for the whole design, memory bounded by the chunk.
    C = max(2, min(int(chunk_size), n_starts * dxs.shape[0]))

    def lanes_power(xr, lc, of, n):
        """Power (W) and derivative of flat lanes (parameters `xr`, log loads, offsets, step counts)."""
        n_l = len(xr)
        idx = np.concatenate([np.arange(n_l), np.full(-n_l % C, n_l - 1)])
        lanes = _DesignLane(
            np.asarray(xr, np.float64)[idx],
            np.asarray(lc, np.float64)[idx],
            np.asarray(of, np.float64)[idx],
            np.asarray(n, np.int64)[idx],
        )
        nn = lanes.n_steps
        out, _ = run_lanes(
            _design_lane,
            dcfg,
            lanes,
            prob,
            n_lanes=idx.size,
            cost=nn,
            per_chunk=lambda i: np.asarray(nn[i].max()),
            chunk_size=C,
            progress=False,
            desc="design",
        )
        return np.asarray(out["power"])[:n_l], np.asarray(out["jac"])[:n_l]

    def evaluate(xs, log_c):
        """Objective (mean power over the samples, W), its derivative and every sample's power, per row
        of `xs`: `len(xs) * K` lanes, each sample with its row's step count."""
        S_ = xs.shape[0]
        n = _steps(s, xs, cons.inertia)
        xr = (xs[:, None, :] + dxs[None, :, :]).reshape(S_ * K, 9)
        val, jac = lanes_power(xr, np.repeat(log_c, K), np.tile(ofs, S_), np.repeat(n, K))
        val = val.reshape(S_, K)
        return val.mean(axis=1), jac.reshape(S_, K, -1).mean(axis=1), val

    # ---- starts: the given body and resonance designs at the record's strongest lines
    lines_hz, lines_acc = _record_lines(base, offset, t1, n_lines)
    jbase = jnp.asarray(xbase)
    starts_z = [_z_from_x(xbase, xbase, free, ca, density_mode)]
    origins = ["given body"]
    resonance = None  # the resonance-only design at the dominant line (a comparison)
    skipped = []
    for ratio in START_RATIOS:
        for k, f in enumerate(lines_hz):
            target = float(f * ratio)
            try:
                res = design_for_resonance(target, init, free=free, fixed=fixed, constraints=cons, g=g)
            except ValueError as e:
                skipped.append(f"line {f:.4g} Hz x {ratio:.3g}: {str(e).split(':')[0]}")
                continue
            if k == 0 and ratio == 1.0:
                resonance = res
            starts_z.append(_z_from_x(np.asarray(res.linear.base), xbase, free, ca, density_mode))
            origins.append(f"resonance design at line {f:.4g} Hz" + ("" if ratio == 1.0 else f" / {1 / ratio:.3g}"))
    n_spec = len(starts_z)
    j = 0
    while len(starts_z) < n_starts:  # jittered copies of the spectral starts
        src = 1 + j % max(n_spec - 1, 1) if n_spec > 1 else 0
        starts_z.append(starts_z[src] + rng.normal(0.0, 0.3, len(free)))
        origins.append(f"jittered copy of start {src} ({origins[src]})")
        j += 1
    z = np.asarray(starts_z[:n_starts], np.float64)
    origins = origins[:n_starts]
    S = z.shape[0]
    xs0 = np.asarray(_decode_batch(jnp.asarray(z), jbase, free, ca, density_mode))

    # ---- the load of every start: fixed, or the best of a log grid
    llo, lhi = math.log(lo), math.log(hi)
    if load is None:
        grid = np.geomspace(lo, hi, n_grid)
        c0 = []
        for x in xs0:
            p = _grid_powers(s, body_from_params(jnp.asarray(x), cons.inertia), grid)
            c0.append(grid[int(np.nanargmax(p))] if np.any(np.isfinite(p)) else math.sqrt(lo * hi))
        t = np.clip((np.log(np.asarray(c0)) - llo) / (lhi - llo), 1e-3, 1 - 1e-3)
        u = np.log(t / (1 - t))
    else:
        u = np.zeros(S)

    def log_load(u):
        return np.full(S, math.log(load)) if load is not None else llo + (lhi - llo) / (1 + np.exp(-u))

    # ---- gradient ascent on log power
    opt = optax.adam(learning_rate)
    p = np.concatenate([z, u[:, None]], axis=1)
    state = opt.init(jnp.asarray(p))
    hist_val = np.full((S, steps + 1), np.nan)
    hist = [[] for _ in range(S)]
    best_val = np.full(S, -np.inf)
    best_p = p.copy()
    best_aux = [None] * S
    best_grad = np.zeros_like(p)
    start_power = None
    scale = np.ones(S)  # per-start step scale: halved when a step loses much of the best power
    for it in range(steps + 1):
        zz, uu = p[:, :-1], p[:, -1]
        xs = np.asarray(_decode_batch(jnp.asarray(zz), jbase, free, ca, density_mode))
        lc = log_load(uu)
        val, jac, ps = evaluate(xs, lc)
        if it == 0:
            start_power = ps[:, 0].copy()
        J = np.asarray(_decode_jacobian_batch(jnp.asarray(zz), jbase, free, ca, density_mode))
        g_z = np.einsum("sm,smf->sf", jac[:, :m], J[:, list(dcfg.moved), :])
        sig = 1 / (1 + np.exp(-uu))
        g_u = jac[:, m] * (lhi - llo) * sig * (1 - sig) if load is None else np.zeros(S)
        grad = np.concatenate([g_z, g_u[:, None]], axis=1) / np.where(val > 0, val, np.nan)[:, None]
        ok = np.isfinite(val) & np.all(np.isfinite(grad), axis=1) & (val > 0)
        grad = np.where(ok[:, None], grad, 0.0)
        gn = np.linalg.norm(grad, axis=1)
        grad = grad * np.minimum(1.0, max_grad_norm / np.maximum(gn, 1e-300))[:, None]
        improved = ok & (val > best_val)
        for k in range(S):
            hist_val[k, it] = val[k]
            hist[k].append(
                dict(
                    objective=float(val[k]),
                    power=float(ps[k, 0]),
                    load=float(math.exp(lc[k])),
                    params={n: float(xs[k, _IDX[n]]) for n in free},
                    grad_norm=float(gn[k]),
                    polish=False,
                    step_scale=float(scale[k]),
                )
            )
            if improved[k]:
                best_val[k], best_p[k], best_grad[k] = val[k], p[k], grad[k]
                best_aux[k] = (xs[k].copy(), float(lc[k]), jac[k].copy(), ps[k].copy())
        if it == steps:
            break
        # A step that lost more than 30 % of the start's best power (the resonance is sharp) goes back
        # to the best point with half the step; a successful one lets the step grow back.
        lost = ~(val >= 0.7 * best_val) & np.isfinite(best_val)
        scale = np.where(lost, 0.5 * scale, np.minimum(1.0, 1.5 * scale))
        p[lost] = best_p[lost]
        grad[lost] = best_grad[lost]
        upd, state = opt.update(jnp.asarray(-grad), state, jnp.asarray(p))
        p = p + scale[:, None] * np.asarray(upd)
        if load is not None:
            p[:, -1] = 0.0

    if not np.any(np.isfinite(best_val)):
        raise ValueError(
            "no start gave a finite power (every fixed-step run failed or harvested nothing): try a larger "
            "steps_per_period, a lower load_bounds upper end, or a longer t1"
        )
    kbest = int(np.nanargmax(np.where(np.isfinite(best_val), best_val, -np.inf)))
    if load is None and polish_rounds:
        best_aux[kbest], best_val[kbest], polished = _polish_load(
            evaluate, best_aux[kbest], best_val[kbest], S, m, llo, lhi, polish_rounds
        )
        hist[kbest].extend(polished)
    x_fin, lc_fin, jac_fin, ps_fin = best_aux[kbest]
    body = body_from_params(jnp.asarray(x_fin), cons.inertia)
    c_fin = math.exp(lc_fin)
    power = float(ps_fin[0])

    # ---- gradient in physical units (objective per unit of each free parameter, and per N m s of load)
    gradient = {}
    for k, n in enumerate(free):
        gradient[n] = float(jac_fin[k])
    gradient["load"] = float(jac_fin[m]) / c_fin

    # ---- constraint report, resonance, stages
    viol, act = check_design(x_fin, cons, free=free)
    z_fin = best_p[kbest, :-1]
    _, _, _, Li, Ui = _decode_jit(jnp.asarray(z_fin), jbase, free, ca, density_mode)
    sig_fin = np.stack([1 / (1 + np.exp(-z_fin)), np.zeros_like(z_fin)])
    act = sorted(set(act + _active_from_sigmoid(free, sig_fin, [int(Li[n]) for n in free], [int(Ui[n]) for n in free])))
    if load is None:
        tu = (lc_fin - llo) / (lhi - llo)
        if tu < 1e-3 or tu > 1 - 1e-3:
            act.append(f"load at its {'lower' if tu < 0.5 else 'upper'} bound ({c_fin:.3g} N m s)")
    # the comparisons' bodies, and every predicted resonance in one call of the shape that
    # design_for_resonance (the starts) has compiled already
    refs = []
    if compare:
        paper = _paper_geometry(x_fin, cons.density)
        size = (
            f"mass {float(paper.mass) * 1e3:.4g} g"
            if cons.density is None
            else f"density {cons.density:.4g} kg/m^3 (mass {float(paper.mass) * 1e3:.4g} g)"
        )
        refs.append(
            (
                "paper-I",
                paper,
                f"paper-I's proportions and delta at the design's length a1 = {x_fin[0] * 1e3:.4g} mm and {size}, "
                "its best load",
            )
        )
        if resonance is not None:
            refs.append(
                (
                    "resonance",
                    resonance.body,
                    f"design_for_resonance at the dominant line {lines_hz[0]:.4g} Hz (predicted resonance there), "
                    "its best load",
                )
            )
        else:
            skipped.append("resonance comparison: design_for_resonance at the dominant line failed")
    rows = [xs0[kbest], x_fin] + [params_from_body(b) for _, b, _ in refs]
    rows += [x_fin] * (_RESONANCE_ROWS - len(rows))  # the shape design_for_resonance compiled
    pred_all = np.asarray(_true_resonance_batch(jnp.asarray(np.stack(rows)), gj, cons.inertia)[0])
    start_body = body_from_params(jnp.asarray(xs0[kbest]), cons.inertia)
    stages = {
        "spectrum": HarvesterStage(
            start_body,
            float(math.exp(log_load(u)[kbest])),
            float(start_power[kbest]),
            float(pred_all[0]),
            origins[kbest],
        ),
        "power": HarvesterStage(body, c_fin, power, float(pred_all[1]), f"gradient ascent from {origins[kbest]}"),
    }

    # ---- independent re-measurement and comparisons
    checked = _remeasure(s, body, c_fin, rm)
    comparisons = {}
    comp_bodies = []
    if compare:
        for i, (name, b, desc) in enumerate(refs):
            c_b, p_b = (
                (load, float(_grid_powers(s, b, np.full(n_grid, load))[0]))  # the grid's batch: no new compile
                if load is not None
                else _search_load(s, b, (lo, hi), n_grid, 2)
            )
            chk = _remeasure(s, b, c_b, rm)
            pred = float(pred_all[2 + i])
            comparisons[name] = HarvesterComparison(
                name, desc, b, c_b, p_b, pred, chk, power / p_b, checked.power / chk.power
            )
            comp_bodies.append((name, b, c_b))

    # ---- robustness spread (same samples for the design and the comparisons)
    robustness = None
    if K > 1:
        kind = " and ".join(k for k, on in (("tolerances", bool(tol_dx)), ("segments", seg is not None)) if on)
        samples = [dict(offset=float(ofs[i]), dx={n: float(dxs[i, _IDX[n]]) for n in tol_dx}) for i in range(K)]
        robustness = dict(
            kind=kind,
            tolerances=dict(tol_dx),
            segments=None if seg is None else seg.tolist(),
            n_samples=K,
            samples=samples,
            **_spread(ps_fin),
        )
        if comp_bodies:
            xs_c = np.stack([params_from_body(b) for _, b, _ in comp_bodies])
            ps_c = evaluate(xs_c, np.log([c for _, _, c in comp_bodies]))[2]
            robustness["comparisons"] = {name: _spread(ps_c[i]) for i, (name, _, _) in enumerate(comp_bodies)}

    report = dict(
        violated_constraints=viol,
        active_constraints=act,
        params={n: float(x_fin[_IDX[n]]) for n in PARAMS if cons.inertia == "free" or not n.startswith("k")},
        units={n: _UNITS[n] for n in PARAMS},
        free=list(free),
        inertia=cons.inertia,
        method=method,
        steps_per_period=float(spp),
        n_steps=int(_steps(s, x_fin[None], cons.inertia)[0]),
        load_bounds=(lo, hi),
        load_fixed=load is not None,
        t1=t1,
        t_avg=t_avg,
        remeasure=dict(rm),
        n_starts=S,
        n_lanes=S * K,
        chunk_size=C,
        chosen_start=kbest,
        skipped_starts=skipped,
        drag=None if drag is None else repr(drag),
    )
    starts = tuple(
        dict(
            origin=origins[k],
            load=float(math.exp(log_load(u)[k])),
            start_power=float(start_power[k]),
            final_power=float(best_val[k]),
            params={n: float(xs0[k, _IDX[n]]) for n in free},
        )
        for k in range(S)
    )
    ro = types.MappingProxyType
    return HarvesterDesign(
        body=body,
        load=c_fin,
        load_fraction=float(load_fraction),
        power=power,
        objective=float(best_val[kbest]),
        window=(t1 - t_avg, t1),
        offset=offset,
        remeasured=checked,
        gradient=ro(gradient),
        predicted_hz=float(pred_all[1]),
        lines_hz=_readonly(lines_hz),
        lines_accel=_readonly(lines_acc),
        stages=ro(stages),
        comparisons=ro(comparisons),
        history=tuple(hist[kbest]),
        histories=_readonly(hist_val),
        starts=starts,
        robustness=None if robustness is None else ro(robustness),
        report=ro(report),
    )


def _polish_load(evaluate, aux, best, S, m, llo, lhi, rounds):
    """Polish the load of one design, its geometry fixed: the objective and its derivative in
    log c_e at `S` loads around the best per round (one call of the compiled program), the
    next centre where the derivative changes sign (linear interpolation), the spacing shrinking."""
    x, lc, jac, ps = aux
    w = 0.5  # half-width in log c_e
    hist = []
    for _ in range(rounds):
        if S >= 3:
            cand = lc + w * np.linspace(-1.0, 1.0, S)
        else:
            d = jac[m]
            cand = lc + w * np.sign(d if d != 0 else 1.0) * np.array([1.0, -1.0])[:S]
        cand = np.clip(cand, llo, lhi)
        val, jc, pc = evaluate(np.repeat(x[None], S, axis=0), cand)
        d = jc[:, m]
        fin = np.isfinite(val)
        for k in range(S):
            hist.append(
                dict(
                    objective=float(val[k]),
                    power=float(pc[k, 0]),
                    load=float(math.exp(cand[k])),
                    params=None,
                    grad_norm=float(abs(d[k]) / val[k]) if fin[k] and val[k] > 0 else math.nan,
                    step_scale=math.nan,
                    polish=True,
                )
            )
        if fin.any():
            j = int(np.nanargmax(np.where(fin, val, -np.inf)))
            if val[j] > best:
                best, lc, jac, ps = float(val[j]), float(cand[j]), jc[j].copy(), pc[j].copy()
        if S >= 3:
            # the zero of d P / d log c_e next to the best candidate, between a + and a - derivative
            centre = lc
            for i in range(S - 1):
                if fin[i] and fin[i + 1] and d[i] > 0 >= d[i + 1] and abs(cand[i] - lc) <= 2 * w / (S - 1) + 1e-12:
                    centre = cand[i] + (cand[i + 1] - cand[i]) * d[i] / (d[i] - d[i + 1])
            lc_next = centre
            w = 2 * w / (S - 1)
        else:
            lc_next = lc
            w = 0.5 * w
        lc_try = float(np.clip(lc_next, llo, lhi))
        if lc_try != lc:
            val, jc, pc = evaluate(np.repeat(x[None], S, axis=0), np.full(S, lc_try))
            if np.isfinite(val[0]) and val[0] > best:
                best, lc, jac, ps = float(val[0]), lc_try, jc[0].copy(), pc[0].copy()
            hist.append(
                dict(
                    objective=float(val[0]),
                    power=float(pc[0, 0]),
                    load=float(math.exp(lc_try)),
                    params=None,
                    grad_norm=math.nan,
                    step_scale=math.nan,
                    polish=True,
                )
            )
    return (x, lc, jac, ps), best, hist


def _spread(ps) -> dict:
    ps = np.asarray(ps, np.float64)
    return dict(
        mean=float(np.mean(ps)), std=float(np.std(ps)), min=float(np.min(ps)), max=float(np.max(ps)), powers=ps.tolist()
    )
