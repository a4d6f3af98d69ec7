r"""A rattleback as a vibration-energy harvester: an electromagnetic load on its spin.

A magnet in the body and a coil under the platform give a torque opposing spin about
the vertical, $\tau = -c_e(\omega\cdot\hat u)\hat u$ (`SpinLoad`), which absorbs
$c_e n^2$ with $n$ the spin rate. With a coil of internal resistance $R_c$ feeding a
load $R_L$, $c_e = k^2/(R_L + R_c)$ for a motor constant $k$ and the load receives the
fraction $R_L/(R_L + R_c)$ of it (`coil_load`).

Three extra states are integrated beside $(\omega, \hat u)$: the work injected by the
platform and the work dissipated in total (`dissipated_power`, load included), both in
units of the body's energy scale $E_0 = M g a_3$ so the solver's tolerances apply to
them as to the rest, and $\int n^2 dt$, from which the load's work is $c_e\int n^2 dt$. Energy bookkeeping is then
$W_{inj} = W_{load} + W_{other} + \Delta E$, closed to solver tolerance.
"""

from __future__ import annotations

import json
import typing

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._accuracy import COARSE_RATIO, companion_stepping, estimate
from ._batch.runner import choose_executor, run_lanes
from ._body import Rattleback
from ._checks import check_below_g, check_finite, check_state, check_window, is_traced
from ._constants import G
from ._dissipation import AbstractDissipation, Dissipations, SpinLoad
from ._dynamics import Model, dissipated_power, energy, injected_power, spin_rate, vector_field
from ._excitation import AbstractExcitation, Sinusoid
from ._integrate import ADAPTIVE_SOLVERS, SUCCESSFUL, UNROLL, Adaptive, Fixed, integrate, lane_dtmax
from ._simulate import upright_state
from ._stepping import BODY_FIELDS as _BODY_FIELDS
from ._stepping import UNKNOWN_HORIZON_STEPS, body_mode_hz, lane_step_estimate, plan_stepping
from ._validate import check_body, check_excitation


def _harvest_field(t, z, args):
    """The 6-state field plus the works: injected and dissipated (in units of e0) and the
    integral of n^2."""
    model, e0 = args
    y = z[:6]
    dy = vector_field(t, y, model)
    n = spin_rate(y)
    p_inj = injected_power(t, y, model)
    p_diss = -dissipated_power(y, model)  # >= 0 for passive dissipation
    return jnp.concatenate([dy, jnp.stack([p_inj / e0, n**2, p_diss / e0])])


class HarvestResult(eqx.Module):
    r"""Outcome of one (or a batch of) harvesting runs; every field has the batch shape.

    **Fields:**

    - `power`: mean electrical power delivered to the load over the window,
        $\phi\,c_e\langle n^2\rangle$ (W), NaN on a failed lane.
    - `absorbed_power`: mean power the electromagnetic load absorbs, $c_e\langle n^2\rangle$ (W).
    - `injected_power`: mean power the platform injects over the window (W).
    - `dissipated_power`: mean power dissipated by everything (load included) (W).
    - `efficiency`: `power / injected_power` over the window.
    - `mean_spin`: RMS spin rate $\sqrt{\langle n^2\rangle}$ over the window (rad/s).
    - `final_spin`: spin rate at $t_1$ (rad/s).
    - `work_injected`, `work_load`, `work_dissipated`, `energy_change`: over $[0, t_1]$ (J).
    - `bookkeeping_residual`: $W_{inj} - W_{diss} - \Delta E$ over $[0, t_1]$ (J).
    - `ok`: the solve succeeded and stayed finite.
    - `status`: the `LaneStatus` code (`STATUS_MEANINGS`).
    - `num_steps`: solver steps taken.
    """

    power: Array
    absorbed_power: Array
    injected_power: Array
    dissipated_power: Array
    efficiency: Array
    mean_spin: Array
    final_spin: Array
    work_injected: Array
    work_load: Array
    work_dissipated: Array
    energy_change: Array
    bookkeeping_residual: Array
    ok: Array
    status: Array
    num_steps: Array


class _Cfg(typing.NamedTuple):
    """Static part of a harvesting batch."""

    method: str  # an adaptive solver name, or "fixed-<tableau>"
    max_steps: int
    has_drag: bool
    estimate: bool = False  # a companion run for the error estimate of `power` (`_accuracy`)


class _Lane(eqx.Module):
    """One harvesting run's own inputs (leading axis = lanes in a batch)."""

    base: AbstractExcitation
    load: jax.Array
    load_fraction: jax.Array
    dtmax: jax.Array  # adaptive largest step (s)
    n_steps: jax.Array  # fixed-step paths: steps over [0, t1]


class _Shared(eqx.Module):
    body: Rattleback
    drag: typing.Any
    y0: jax.Array
    t1: jax.Array
    t_avg: jax.Array
    rtol: jax.Array
    atol: jax.Array
    g: jax.Array


def _lane(cfg: _Cfg, lane: _Lane, shared: _Shared, n_loop=None) -> dict:
    """One harvesting run; pure and traceable. Returns the `HarvestResult` fields."""
    spin = SpinLoad(lane.load)
    diss = spin if not cfg.has_drag else Dissipations((shared.drag, spin))
    model = Model(shared.body, lane.base, diss, shared.g)
    body = shared.body
    e0 = body.mass * model.g * body.semi_axes[2]  # energy scale M g a3
    z0 = jnp.concatenate([shared.y0, jnp.zeros(3)])
    t1, t_avg = shared.t1, shared.t_avg
    scale = jnp.stack([e0, lane.load, e0])  # extra states: W_inj/e0, int n^2 dt, W_diss/e0

    if cfg.method.startswith("fixed-"):
        stepping = Fixed(lane.n_steps, cfg.method.removeprefix("fixed-"), n_loop)
    else:
        stepping = Adaptive(shared.rtol, shared.atol, lane.dtmax, ADAPTIVE_SOLVERS[cfg.method]())

    def run(stepping):
        return integrate(
            z0,
            t1=t1,
            args=(model, e0),
            stepping=stepping,
            field=_harvest_field,
            ts=jnp.stack([t1 - t_avg, t1]),
            max_steps=cfg.max_steps,
        )

    def absorbed(o):
        """Mean powers over the window (the fixed path starts it at a grid point)."""
        return (o.ys[1][6:] - o.ys[0][6:]) * scale / (o.ts[1] - o.ts[0])

    out = run(stepping)
    za, zb = out.ys[0], out.ys[1]
    window = out.ts[1] - out.ts[0]
    ok = out.status == SUCCESSFUL
    w_win = absorbed(out)
    mean_n2 = (zb[7] - za[7]) / window
    p_abs = w_win[1]
    p_el = lane.load_fraction * p_abs
    dE = energy(zb[:6], model) - energy(shared.y0, model)
    w_tot = zb[6:] * scale
    resid = w_tot[0] - w_tot[2] - dE

    def mark(x):
        return jnp.where(ok, x, jnp.nan)

    res = dict(
        power=mark(p_el),
        absorbed_power=mark(p_abs),
        injected_power=mark(w_win[0]),
        dissipated_power=mark(w_win[2]),
        efficiency=mark(p_el / w_win[0]),
        mean_spin=mark(jnp.sqrt(mean_n2)),
        final_spin=mark(spin_rate(zb[:6])),
        work_injected=mark(w_tot[0]),
        work_load=mark(w_tot[1]),
        work_dissipated=mark(w_tot[2]),
        energy_change=mark(dE),
        bookkeeping_residual=mark(resid),
        ok=ok,
        status=out.status,
        num_steps=out.num_steps,
    )
    if cfg.estimate:
        res["power_coarse"] = lane.load_fraction * absorbed(run(companion_stepping(stepping)))[1]
    return res


@eqx.filter_jit
def _run_batch(cfg, lanes, shared, n_loop):
    return jax.vmap(lambda ln: _lane(cfg, ln, shared, n_loop))(lanes)


def _is_traced(*xs):
    return is_traced(*xs)


def _check_load(load, load_fraction):
    check_finite("load", load)
    ln = np.asarray(load, dtype=np.float64)
    if np.any(ln < 0):
        raise ValueError(f"load (c_e) must be >= 0 N m s, got {ln[ln < 0].ravel()[0]!r}")
    fr = np.asarray(load_fraction, dtype=np.float64)
    if not np.all(np.isfinite(fr) & (fr >= 0) & (fr <= 1)):
        raise ValueError(f"load_fraction must lie in [0, 1], got {load_fraction!r}")


def check_no_coulomb(contact, name: str) -> None:
    """The harvester functions run the rolling model only: `contact` must be `None` or
    `RollingContact()`.

    **Raises:** `TypeError` for an object that is not a contact law; `ValueError` for a
    `CoulombContact`, naming the function."""
    from ._contact_law import check_contact, is_coulomb

    check_contact(contact)
    if is_coulomb(contact):
        raise ValueError(
            f"{name} with contact=CoulombContact is not built yet: the harvester runs the rolling model only "
            "(contact=None or RollingContact(), accelerations below g); for slip, flight and impacts use "
            "rattlejax.sweep(..., contact=CoulombContact(mu, restitution)) or simulate"
        )


def harvest(
    body: Rattleback,
    base: AbstractExcitation,
    *,
    load: Float[ArrayLike, "*batch"],
    t1: float,
    t_avg: float,
    load_fraction: Float[ArrayLike, "*batch"] = 1.0,
    drag: AbstractDissipation | None = None,
    y0: Float[ArrayLike, 6] | None = None,
    batched_base: bool = False,
    method: str = "auto",
    tol: float | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    dtmax_periods: float = 0.1,
    max_steps: int | None = None,
    steps_per_period: float | None = None,
    dt_max: float | None = None,
    g: float = G,
    contact=None,
) -> HarvestResult:
    r"""Run a harvester: the body on `base`, with load $c_e$, and its energy budget.

    **Arguments:**

    - `body`: a single `Rattleback`.
    - `base`: the platform excitation (any `AbstractExcitation`). With
        `batched_base=True` its leaves carry a leading batch axis matching `load`.
    - `load`: load coefficient(s) $c_e$ (N m s, >= 0); an array gives a batch.
    - `t1`: run length (s); the run starts from `y0` at t = 0.
    - `t_avg`: averaging window (s), the means are over $[t_1 - t_{avg}, t_1]$.
    - `load_fraction`: fraction $R_L/(R_L+R_c)$ of the absorbed power that reaches the
        electrical load (in [0, 1], default 1).
    - `drag`: other dissipation (e.g. `paper_drag()`), default none (conservative body).
    - `y0`: initial state, default `upright_state()` (the paper's).
    - `batched_base`: whether `base` carries a batch axis.
    - `method`, `tol`, `rtol`, `atol`, `dtmax_periods`, `max_steps`, `steps_per_period`,
        `dt_max`: the stepping options every batch function takes (`STEPPING_DEFAULTS`,
        docs/sweeps.md). `"auto"` is adaptive Dopri8 here; the fixed-step methods
        (`"fixed-dopri8"`, ...) start the window at the first step at or after
        $t_1 - t_{avg}$ and average over the window actually covered. `dtmax_periods` is
        per lane, of the shortest period of `base` (`max_freq_hz` or `freq_hz`). `tol` is
        refused (no refinement here: set `rtol`/`atol`). The works are integrated in units
        of $M g a_3$, so `atol` is relative to that energy scale for them.
    - `g`: gravity (m/s^2).
    - `contact`: `None` or `RollingContact()`; a `CoulombContact` is refused (not built
        yet for the harvester).

    **Returns:**

    A `HarvestResult` whose fields have the broadcast shape of `load` and
    `load_fraction` (and of the base batch). Failed lanes have `ok = False` and NaN values.

    **Raises:**

    `ValueError` for a negative load, `load_fraction` outside [0, 1], bad times, a bad
    body or state, a base acceleration reaching g.
    """
    check_no_coulomb(contact, "harvest")
    if y0 is None:
        y0 = upright_state()
    traced = _is_traced(body, base, load, load_fraction, y0, t1, t_avg)
    plan = plan_stepping(
        "harvest",
        method=method,
        tol=tol,
        rtol=rtol,
        atol=atol,
        dtmax_periods=dtmax_periods,
        max_steps=max_steps,
        steps_per_period=steps_per_period,
        dt_max=dt_max,
    )
    core, adaptive, spp = plan.core, plan.adaptive, plan.steps_per_period
    if not traced:
        check_body(body)
        check_state(y0)
        check_window(t1, t_avg)
        _check_load(load, load_fraction)
        check_excitation(base, g=None)
        check_below_g("base.peak_accel()", base.peak_accel(), g)
    load = jnp.asarray(load, jnp.float64)
    load_fraction = jnp.asarray(load_fraction, jnp.float64)
    if batched_base:
        nb = jax.tree_util.tree_leaves(base)[0].shape[0]
        shape = jnp.broadcast_shapes(load.shape, load_fraction.shape, (nb,))
        if len(shape) != 1:
            raise ValueError(f"with batched_base, load and load_fraction must be scalars or shape ({nb},)")
        # scalar leaves (e.g. a Sinusoid's default phase) are shared by every lane
        bases = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (nb,)) if jnp.ndim(x) == 0 else x, base)
    else:
        shape = jnp.broadcast_shapes(load.shape, load_fraction.shape)
    n = int(np.prod(shape)) if shape else 1
    if not batched_base:
        bases = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x)), base)
    dt = lane_dtmax(bases, n, plan.dtmax_periods)
    # each lane's forcing frequency (Hz; 0 for a base without one), on the host
    f_lane = None if traced else np.where(np.isfinite(np.asarray(dt)), plan.dtmax_periods / np.asarray(dt), 0.0)
    if adaptive:
        n_steps = jnp.zeros(n, jnp.int64)
        max_steps = plan.step_limit(t1, np.inf if f_lane is None else float(np.max(f_lane)), "harvest")
    else:
        if f_lane is None:
            raise ValueError("the fixed-step harvester needs concrete inputs (its step counts are chosen on the host)")
        f_body = body_mode_hz({k: np.asarray(getattr(body, k))[None] for k in _BODY_FIELDS}, float(g))
        n_steps = jnp.asarray(
            lane_step_estimate(
                f_lane, f_body, t1=float(t1), steps_per_period=spp, dt_max=plan.dt_max, multiple=UNROLL[core]
            )
        )
        max_steps = plan.max_steps or UNKNOWN_HORIZON_STEPS  # unused by the fixed-step loop
    if plan.dt_max is not None:
        dt = jnp.minimum(dt, plan.dt_max)
    lanes = _Lane(
        bases, jnp.broadcast_to(load, shape).reshape(n), jnp.broadcast_to(load_fraction, shape).reshape(n), dt, n_steps
    )
    cfg = _Cfg(core if adaptive else f"fixed-{core}", max_steps, drag is not None)
    out = _run_batch(cfg, lanes, _shared(body, drag, y0, t1, t_avg, plan.rtol, plan.atol, g), jnp.max(n_steps))
    return jax.tree_util.tree_map(lambda x: x.reshape(shape), HarvestResult(**out))


def _shared(body, drag, y0, t1, t_avg, rtol, atol, g) -> _Shared:
    f = lambda x: jnp.asarray(x, jnp.float64)  # noqa: E731
    return _Shared(body, drag, f(y0), f(t1), f(t_avg), f(rtol), f(atol), f(g))


def harvested_power(
    body: Rattleback,
    freq_hz: Float[ArrayLike, "*batch"],
    *,
    accel_amplitude: Float[ArrayLike, "*batch"],
    load: Float[ArrayLike, "*batch"],
    t1: float,
    t_avg: float,
    load_fraction: Float[ArrayLike, "*batch"] = 1.0,
    drag: AbstractDissipation | None = None,
    method: str = "auto",
    tol: float | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    dtmax_periods: float = 0.1,
    max_steps: int | None = None,
    steps_per_period: float | None = None,
    dt_max: float | None = None,
    g: float = G,
) -> Float[Array, "*batch"]:
    r"""Mean electrical power of a rattleback harvester on a sinusoidally vibrating platform (W).

    $P = \phi\,\frac{1}{t_{avg}}\int_{t_1 - t_{avg}}^{t_1} c_e\,n(t)^2\,dt$, from the
    paper's initial condition (`upright_state()`) at t = 0, with the platform
    acceleration $A\cos(2\pi f t)$ and the load torque $-c_e(\omega\cdot\hat u)\hat u$.

    Broadcasts over `freq_hz`, `accel_amplitude`, `load` and `load_fraction` (one
    compiled, vmapped solve for the whole batch), and can itself be used under
    `jax.vmap` / `jax.jit` (validation is skipped for traced inputs).

    **Arguments:**

    - `body`: a single `Rattleback`.
    - `freq_hz`: base frequency $f$ (Hz, > 0).
    - `accel_amplitude`: base acceleration amplitude $A$ (m/s^2, $|A| < g$).
    - `load`: load coefficient $c_e$ (N m s, >= 0).
    - `t1`: run length (s).
    - `t_avg`: averaging window (s), $0 < t_{avg} \le t_1$.
    - `load_fraction`: $\phi = R_L/(R_L+R_c)$, in [0, 1] (default 1).
    - `drag`: other dissipation, default none.
    - `method`, `tol`, `rtol`, `atol`, `dtmax_periods`, `max_steps`, `steps_per_period`,
        `dt_max`: the stepping options, as in `harvest`.
    - `g`: gravity (m/s^2).

    **Returns:**

    Mean power (W), broadcast shape; NaN on a failed lane.

    **Raises:**

    `ValueError` for a non-positive frequency, negative load, bad window, or an
    amplitude reaching g.
    """
    if not _is_traced(freq_hz, accel_amplitude):
        fz = np.asarray(freq_hz, dtype=np.float64)
        if not np.all(np.isfinite(fz) & (fz > 0)):
            raise ValueError(f"freq_hz must be > 0 Hz, got {fz[~(np.isfinite(fz) & (fz > 0))].ravel()[0]!r}")
        check_finite("accel_amplitude", accel_amplitude)
    freq = jnp.asarray(freq_hz, jnp.float64)
    amp = jnp.asarray(accel_amplitude, jnp.float64)
    load = jnp.asarray(load, jnp.float64)
    phi = jnp.asarray(load_fraction, jnp.float64)
    shape = jnp.broadcast_shapes(freq.shape, amp.shape, load.shape, phi.shape)
    n = int(np.prod(shape)) if shape else 1
    base = Sinusoid(jnp.broadcast_to(amp, shape).reshape(n), jnp.broadcast_to(freq, shape).reshape(n))
    res = harvest(
        body,
        base,
        load=jnp.broadcast_to(load, shape).reshape(n),
        load_fraction=jnp.broadcast_to(phi, shape).reshape(n),
        t1=t1,
        t_avg=t_avg,
        drag=drag,
        method=method,
        tol=tol,
        rtol=rtol,
        atol=atol,
        dtmax_periods=dtmax_periods,
        max_steps=max_steps,
        steps_per_period=steps_per_period,
        dt_max=dt_max,
        batched_base=True,
        g=g,
    )
    return res.power.reshape(shape)


def coil_load(motor_constant: float, r_load: ArrayLike, r_coil: float) -> tuple[Array, Array]:
    r"""Load coefficient and load fraction of a coil harvester.

    With EMF $k n$ ($k$ the motor constant, V s/rad = N m/A), coil resistance $R_c$ and
    load $R_L$: current $i = k n/(R_L+R_c)$, torque $k i$, so $c_e = k^2/(R_L+R_c)$ and
    the load receives $i^2 R_L = \phi\,c_e n^2$ with $\phi = R_L/(R_L+R_c)$.

    **Arguments:**

    - `motor_constant`: $k$ (N m/A, > 0).
    - `r_load`: $R_L$ (ohm, >= 0).
    - `r_coil`: $R_c$ (ohm, >= 0), with $R_L + R_c > 0$.

    **Returns:**

    `(c_e, load_fraction)`.

    **Raises:**

    `ValueError` for a non-positive motor constant or negative resistances.
    """
    k = float(motor_constant)
    rl = np.asarray(r_load, dtype=np.float64)
    rc = float(r_coil)
    if not (np.isfinite(k) and k > 0):
        raise ValueError(f"motor_constant must be > 0 N m/A, got {motor_constant!r}")
    if np.any(rl < 0) or rc < 0 or np.any(rl + rc <= 0):
        raise ValueError(f"r_load and r_coil must be >= 0 ohm with r_load + r_coil > 0, got {r_load!r}, {r_coil!r}")
    return jnp.asarray(k**2 / (rl + rc)), jnp.asarray(rl / (rl + rc))


class OptimalLoad(eqx.Module):
    """Result of `optimal_load`.

    **Fields:**

    - `load`: the best load coefficient $c_e$ found (N m s).
    - `power`: mean power at it (W).
    - `loads`, `powers`: every load tried and its power (W; NaN for a failed lane),
        sorted by load.
    """

    load: float
    power: float
    loads: np.ndarray
    powers: np.ndarray


def optimal_load(
    body: Rattleback,
    freq_hz: float,
    *,
    accel_amplitude: float,
    t1: float,
    t_avg: float,
    bounds: tuple[float, float] = (1e-10, 1e-6),
    n_grid: int = 13,
    n_refine: int = 2,
    load_fraction: float = 1.0,
    drag: AbstractDissipation | None = None,
    method: str = "auto",
    tol: float | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    dtmax_periods: float = 0.1,
    max_steps: int | None = None,
    steps_per_period: float | None = None,
    dt_max: float | None = None,
) -> OptimalLoad:
    r"""Load $c_e$ maximising the mean harvested power at one base frequency and amplitude.

    A batched search on a log grid: `n_grid` loads log-spaced in `bounds`, then
    `n_refine` times a new grid of `n_grid` loads between the neighbours of the best
    one. Every load of a round runs in one vmapped solve. The power curve of a
    rattleback is not smooth in $c_e$ (the spin bursts and decays, see
    docs/applications.md), so a grid search is used, not a gradient method.

    **Arguments:**

    - `body`, `freq_hz` (Hz), `accel_amplitude` (m/s^2), `t1`, `t_avg` (s),
        `load_fraction`, `drag`: as in `harvested_power`.
    - `method`, `tol`, `rtol`, `atol`, `dtmax_periods`, `max_steps`, `steps_per_period`,
        `dt_max`: the stepping options, as in `harvest`.
    - `bounds`: `(lo, hi)` search bracket for $c_e$ (N m s), 0 < lo < hi.
    - `n_grid`: loads per round (>= 3).
    - `n_refine`: refinement rounds (>= 0).

    **Returns:**

    An `OptimalLoad`.

    **Raises:**

    `ValueError` for a bad bracket, grid size, or any input `harvested_power` refuses,
    and `RuntimeError` when every lane of the first round failed.
    """
    for name, x, unit in (("freq_hz", freq_hz, "Hz"), ("accel_amplitude", accel_amplitude, "m/s^2")):
        if isinstance(x, (str, bytes)) or np.ndim(x) != 0:
            raise ValueError(
                f"optimal_load optimises one operating point: {name} must be a single number in {unit}, got "
                f"{x!r}; for several, call it once per point, or map the power with harvest_dataset"
            )
    lo, hi = (float(x) for x in bounds)
    if not (0 < lo < hi and np.isfinite(hi)):
        raise ValueError(f"bounds must satisfy 0 < lo < hi (N m s), got {bounds!r}")
    if not (isinstance(n_grid, int) and n_grid >= 3):
        raise ValueError(f"n_grid must be an int >= 3, got {n_grid!r}")
    if not (isinstance(n_refine, int) and n_refine >= 0):
        raise ValueError(f"n_refine must be an int >= 0, got {n_refine!r}")
    loads_all, powers_all = [], []
    grid = np.geomspace(lo, hi, n_grid)
    for r in range(n_refine + 1):
        p = np.asarray(
            harvested_power(
                body,
                freq_hz,
                accel_amplitude=accel_amplitude,
                load=grid,
                t1=t1,
                t_avg=t_avg,
                load_fraction=load_fraction,
                drag=drag,
                method=method,
                tol=tol,
                rtol=rtol,
                atol=atol,
                dtmax_periods=dtmax_periods,
                max_steps=max_steps,
                steps_per_period=steps_per_period,
                dt_max=dt_max,
            )
        )
        loads_all.append(grid)
        powers_all.append(p)
        if r == 0 and not np.any(np.isfinite(p)):
            raise RuntimeError("every lane of the load search failed; try a smaller t1 or looser rtol")
        L = np.concatenate(loads_all)
        P = np.concatenate(powers_all)
        k = int(np.nanargmax(P))
        order = np.argsort(L)
        Ls = L[order]
        j = int(np.searchsorted(Ls, L[k]))
        a = Ls[max(j - 1, 0)]
        b = Ls[min(j + 1, Ls.size - 1)]
        grid = np.geomspace(a, b, n_grid + 2)[1:-1]
    L = np.concatenate(loads_all)
    P = np.concatenate(powers_all)
    order = np.argsort(L)
    k = int(np.nanargmax(P))
    return OptimalLoad(float(L[k]), float(P[k]), L[order], P[order])


def harvest_dataset(
    body: Rattleback,
    freq_hz: ArrayLike,
    accel_amplitude: ArrayLike,
    load: ArrayLike,
    *,
    t1: float,
    t_avg: float,
    load_fraction: float = 1.0,
    drag: AbstractDissipation | None = None,
    y0: ArrayLike | None = None,
    method: str = "auto",
    tol: float | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    dtmax_periods: float = 0.1,
    max_steps: int | None = None,
    steps_per_period: float | None = None,
    dt_max: float | None = None,
    g: float = G,
    contact=None,
    chunk_size: int = 64,
    devices: int | None = None,
    executor="auto",
    progress: bool = False,
):
    """Harvester outcomes over the grid frequency x amplitude x load, as an `xarray.Dataset`.

    Every grid point is a lane of the package's lane runner (sorted by frequency, fixed-size
    chunks, one compile). For a frequency x amplitude map give one load; for frequency x
    load, one amplitude.

    **Arguments:**

    - `body`: a single `Rattleback`.
    - `freq_hz`: base frequencies (Hz), 1-D.
    - `accel_amplitude`: base amplitudes (m/s^2), 1-D.
    - `load`: load coefficients $c_e$ (N m s), 1-D.
    - `t1`, `t_avg`, `load_fraction`, `drag`, `y0`, `g`: as in `harvest`.
    - `method`, `tol`, `rtol`, `atol`, `dtmax_periods`, `max_steps`, `steps_per_period`,
        `dt_max`: the stepping options, as in `harvest` (`"auto"`: adaptive Dopri8).
    - `contact`: as in `harvest`.
    - `chunk_size`, `devices`, `executor`, `progress`: as in `sweep` (`executor="auto"`:
        local worker processes for a map of two or more chunks on a multi-core CPU).

    **Returns:**

    An `xarray.Dataset` on dims `(freq, accel_amplitude, load)` (Hz, m/s^2, N m s) with
    every `HarvestResult` field as a variable (`power` in W, ...), `status` (a
    `LaneStatus` code) and `failed`; failed lanes hold NaN.

    **Raises:**

    `ValueError` for bad inputs (see `harvest`), and for `contact=CoulombContact(...)` (not
    built yet for the harvester).
    """
    import xarray as xr

    from . import _io

    check_no_coulomb(contact, "harvest_dataset")
    f = np.atleast_1d(np.asarray(freq_hz, dtype=np.float64))
    A = np.atleast_1d(np.asarray(accel_amplitude, dtype=np.float64))
    c = np.atleast_1d(np.asarray(load, dtype=np.float64))
    for name, x in (("freq_hz", f), ("accel_amplitude", A), ("load", c)):
        if x.ndim != 1 or x.size == 0:
            raise ValueError(f"{name} must be a non-empty 1-D array")
    if not np.all(np.isfinite(f) & (f > 0)):
        raise ValueError(f"freq_hz must be finite and > 0 Hz, got {f[~(np.isfinite(f) & (f > 0))][0]!r}")
    if not (isinstance(chunk_size, int) and chunk_size >= 1):
        raise ValueError(f"chunk_size must be an int >= 1, got {chunk_size!r}")
    _check_load(c, load_fraction)
    check_window(t1, t_avg)
    check_body(body)
    y0 = upright_state() if y0 is None else y0
    check_state(y0)
    check_below_g("accel_amplitude", A, g)
    plan = plan_stepping(
        "harvest_dataset",
        method=method,
        tol=tol,
        rtol=rtol,
        atol=atol,
        dtmax_periods=dtmax_periods,
        max_steps=max_steps,
        steps_per_period=steps_per_period,
        dt_max=dt_max,
    )
    core, adaptive, spp, method = plan.core, plan.adaptive, plan.steps_per_period, plan.method
    F, AA, C = np.meshgrid(f, A, c, indexing="ij")
    ff, aa, cc = F.ravel(), AA.ravel(), C.ravel()
    n = ff.size
    dt = plan.dtmax_periods / ff
    if plan.dt_max is not None:
        dt = np.minimum(dt, plan.dt_max)
    if adaptive:
        n_steps = np.zeros(n, np.int64)
        max_steps = plan.step_limit(t1, float(ff.max()), "harvest map")
    else:
        f_body = body_mode_hz({k: np.asarray(getattr(body, k))[None] for k in _BODY_FIELDS}, float(g))
        n_steps = lane_step_estimate(
            ff, f_body, t1=float(t1), steps_per_period=spp, dt_max=plan.dt_max, multiple=COARSE_RATIO * UNROLL[core]
        )
        max_steps = plan.max_steps or UNKNOWN_HORIZON_STEPS  # unused by the fixed-step loop
    lanes = _Lane(Sinusoid(aa, ff, np.zeros(n)), cc, np.full(n, float(load_fraction)), dt, n_steps)
    cfg = _Cfg(core if adaptive else f"fixed-{core}", max_steps, drag is not None, True)
    executor = choose_executor(executor, n, chunk_size, devices, None if adaptive else float(n_steps.sum()))
    flat, computed = run_lanes(
        _lane,
        cfg,
        lanes,
        _shared(body, drag, y0, t1, t_avg, plan.rtol, plan.atol, g),
        n_lanes=n,
        cost=ff if adaptive else n_steps,
        per_chunk=lambda idx: np.asarray(n_steps[idx].max()),
        chunk_size=chunk_size,
        devices=devices,
        progress=progress,
        desc="harvest",
        executor=executor,
    )
    dims = ("freq", "accel_amplitude", "load")
    flat.pop("ok")
    p_coarse = flat.pop("power_coarse")
    with np.errstate(invalid="ignore"):
        p_err = estimate(flat["power"], p_coarse, core)
    data = {k: (dims, v.reshape(F.shape)) for k, v in flat.items()}
    data["power_error"] = (dims, p_err.reshape(F.shape))
    data["failed"] = (dims, (flat["status"] != SUCCESSFUL).reshape(F.shape))
    ds = xr.Dataset(
        data,
        coords={"freq": f, "accel_amplitude": A, "load": c},
        attrs={
            "t1": float(t1),
            "t_avg": float(t_avg),
            "load_fraction": float(load_fraction),
            "g": float(g),
            "initial_state": json.dumps(np.asarray(y0, float).tolist()),
            "body": json.dumps({k: np.asarray(getattr(body, k), float).tolist() for k in _BODY_FIELDS}),
        },
    )
    describe_variables(ds)
    _io.finish_batch_dataset(
        ds,
        plan=plan,
        max_steps=max_steps,
        drag=drag,
        executor=executor,
        devices=devices,
        title="rattlejax harvester map: mean electrical power of a rattleback harvester over frequency, "
        "amplitude and load",
        source="rattlejax.harvest_dataset",
    )
    return ds


def describe_variables(ds) -> None:
    """Long names and units of the harvester variables `ds` holds (any subset of those of
    `harvest_dataset`), and the CF flags of its `status`. In place."""
    from . import _io

    for k, doc in _LONG_NAMES.items():
        if k in ds.variables:
            ds[k].attrs["long_name"] = doc
            if k in _UNITS:
                ds[k].attrs["units"] = _UNITS[k]
    if "status" in ds.variables:
        ds["status"].attrs.update(_io.status_attrs())


_UNITS = {
    "power": "W",
    "power_error": "W",
    "absorbed_power": "W",
    "injected_power": "W",
    "dissipated_power": "W",
    "mean_spin": "rad/s",
    "final_spin": "rad/s",
    "work_injected": "J",
    "work_load": "J",
    "work_dissipated": "J",
    "energy_change": "J",
    "bookkeeping_residual": "J",
    "efficiency": "1",
    "num_steps": "1",
    "freq": "Hz",
    "accel_amplitude": "m/s^2",
    "load": "N m s",
}

_LONG_NAMES = {
    "power": "mean electrical power delivered to the load over the window",
    "power_error": "estimated |error| of power (global, from a companion run at half the steps; rattlejax._accuracy)",
    "absorbed_power": "mean power absorbed by the electromagnetic load c_e <n^2>",
    "injected_power": "mean power injected by the platform over the window",
    "dissipated_power": "mean power dissipated (load included) over the window",
    "efficiency": "power / injected_power",
    "mean_spin": "RMS spin rate over the window",
    "final_spin": "spin rate at t1",
    "work_injected": "work injected by the platform over [0, t1]",
    "work_load": "work absorbed by the load over [0, t1]",
    "work_dissipated": "work dissipated over [0, t1]",
    "energy_change": "change of the body's energy over [0, t1]",
    "bookkeeping_residual": "work_injected - work_dissipated - energy_change (solver error)",
    "num_steps": "solver steps taken",
    "failed": "lane failed (status != successful); its values are NaN",
    "freq": "base frequency",
    "accel_amplitude": "platform acceleration amplitude",
    "load": "load coefficient c_e",
}
