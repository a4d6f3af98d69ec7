r"""A vibration-frequency sensor: a bank of rattlebacks tuned over a band.

Each rattleback of the bank spins up fastest when the base frequency is near its own
spin resonance $2 f_{coupled}$ (`predicted_resonance_hz`, paper eq. resonant). All are
shaken by the same base; from which of them spin, and how fast, at a read-out time the
base frequency is estimated.

Bank design (without the inverse-design tool): geometrically similar copies of a
reference body (same density, same $\delta$). For a body scaled by $s$, every length
goes as $s$ and every time as $\sqrt{s}$ (the only time scale is $\sqrt{L/g}$), so its
resonance goes as $s^{-1/2}$: $s_k = (f_{ref}/f_k)^2$. The scaling law is checked
against `predicted_resonance_hz` in the tests. Spin rates scale like frequencies, so
the estimator compares the dimensionless spins $n_k/f_k$.
"""

from __future__ import annotations

import typing

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr
from jaxtyping import Array, ArrayLike, Float

from ._accuracy import companion_stepping, estimate
from ._batch.runner import run_lanes
from ._body import Rattleback
from ._checks import as_real, check_below_g, check_finite, check_read_times
from ._constants import PAPER_TILT, G
from ._dissipation import AbstractDissipation
from ._dynamics import Model, spin_rate
from ._excitation import AbstractExcitation, Sinusoid
from ._integrate import ADAPTIVE_SOLVERS, SUCCESSFUL, Adaptive, default_dtmax, integrate
from ._linear import predicted_resonance_hz
from ._presets import PRESETS
from ._simulate import upright_state
from ._stepping import plan_stepping
from ._validate import check_body, check_excitation


class SensorArray(eqx.Module):
    """A bank of K rattlebacks, sorted by resonance.

    **Fields:**

    - `bodies`: a batched `Rattleback` (leading axis K).
    - `resonances_hz`: predicted spin resonance of each (Hz), increasing, shape (K,).
    - `g`: gravity (m/s^2) the resonances were placed with; every simulation of the bank
        uses it.
    """

    bodies: Rattleback
    resonances_hz: Float[Array, " K"]
    g: float = G

    @property
    def size(self) -> int:
        return int(self.resonances_hz.shape[0])

    def body(self, k: int) -> Rattleback:
        """The k-th body as a single `Rattleback`."""
        return jax.tree_util.tree_map(lambda x: x[k], self.bodies)


def _check_k(K):
    if not (isinstance(K, (int, np.integer)) and not isinstance(K, bool) and K >= 1):
        raise ValueError(f"K (number of rattlebacks) must be an int >= 1, got {K!r}")


def scaled_body(body: Rattleback, scale: float) -> Rattleback:
    """A geometrically similar copy: lengths x `scale`, mass x `scale`^3, inertia x `scale`^5, same delta."""
    s = float(scale)
    if not (np.isfinite(s) and s > 0):
        raise ValueError(f"scale must be > 0, got {scale!r}")
    return Rattleback(
        body.mass * s**3, body.semi_axes * s, body.principal_inertia * s**5, body.delta, body.com_offset * s
    )


def design_array(
    f_lo: float,
    f_hi: float,
    K: int,
    *,
    reference: Rattleback | None = None,
    g: float = G,
    method: str = "scaled",
    design_options: dict | None = None,
) -> SensorArray:
    r"""A bank of K rattlebacks with resonances log-spaced over [f_lo, f_hi] Hz.

    The target resonances are $f_k = f_{lo}(f_{hi}/f_{lo})^{k/(K-1)}$ (for K = 1, the
    geometric mean of the band). Two ways to realise them:

    - `method="scaled"` (default): geometrically similar copies of `reference`, scaled
        by $s_k = (f_{ref}/f_k)^2$ (exact similarity law, no solve). Masses go as
        $s_k^3$, so a wide band means very different sizes (12-30 Hz from paper-I:
        0.2 g to 18 g).
    - `method="design"`: `design_for_resonance(f_k, reference, **design_options)` for
        each target (linear stage only; default free parameters `a1, a2, delta`, mass
        and `a3` kept), so all bodies keep the reference's mass and height. One
        compile (about 10-30 s on 2 cores) then about 0.1 s per body. The bodies are
        not similar, so the estimator's normalisation $|n|/f$ is approximate.

    **Arguments:**

    - `f_lo`, `f_hi`: band edges (Hz), 0 < f_lo <= f_hi (f_lo < f_hi when K > 1).
    - `K`: number of rattlebacks (>= 1).
    - `reference`: body to scale or to start the design from (default the `paper-I`
        preset, resonance 20.13 Hz).
    - `g`: gravity (m/s^2).
    - `method`: `"scaled"` or `"design"`.
    - `design_options`: keyword arguments for `design_for_resonance` (`method="design"`).

    **Returns:**

    A `SensorArray`.

    **Raises:**

    `ValueError` for K < 1, a bad band or method, or (from `design_for_resonance`) a
    target the design constraints cannot reach.
    """
    _check_k(K)
    lo, hi = float(f_lo), float(f_hi)
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo <= hi) or (K > 1 and lo == hi):
        raise ValueError(f"band must satisfy 0 < f_lo < f_hi (Hz), got f_lo={f_lo!r}, f_hi={f_hi!r}")
    if method not in ("scaled", "design"):
        raise ValueError(f"method must be 'scaled' or 'design', got {method!r}")
    if design_options is not None and method != "design":
        raise ValueError("design_options is only used with method='design'")
    ref = PRESETS["paper-I"] if reference is None else reference
    check_body(ref)
    targets = np.array([np.sqrt(lo * hi)]) if K == 1 else np.geomspace(lo, hi, K)
    if method == "design":
        from ._design import design_for_resonance

        opts = dict(design_options or {})
        opts.setdefault("g", g)
        res = [design_for_resonance(float(t), ref, **opts) for t in targets]
        stacked = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *[r.body for r in res])
        return SensorArray(stacked, jnp.asarray([r.predicted_hz for r in res]), float(g))
    f_ref = float(predicted_resonance_hz(ref, g))
    scales = (f_ref / targets) ** 2
    bodies = [scaled_body(ref, s) for s in scales]
    stacked = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *bodies)
    # the similarity law f ~ s^(-1/2) is exact (tests/test_sensor.py checks it against
    # predicted_resonance_hz), so the scaled bodies' resonances need no new eigen-solve
    return SensorArray(stacked, jnp.asarray(f_ref / np.sqrt(scales)), float(g))


def from_bodies(bodies, *, g: float = G) -> SensorArray:
    """A `SensorArray` from a list of single `Rattleback`s (any designs), sorted by resonance.

    **Raises:**

    `ValueError` for an empty list or an invalid body.
    """
    bodies = list(bodies)
    if len(bodies) < 1:
        raise ValueError("K (number of rattlebacks) must be >= 1, got an empty list")
    for b in bodies:
        check_body(b)
    f = np.array([float(predicted_resonance_hz(b, g)) for b in bodies])
    if not np.all(np.isfinite(f)):
        raise ValueError(f"every body needs a finite predicted resonance (stable upright rest), got {f.tolist()}")
    order = np.argsort(f)
    stacked = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *[bodies[i] for i in order])
    return SensorArray(stacked, jnp.asarray(f[order]), float(g))


class _Cfg(typing.NamedTuple):
    max_steps: int
    has_drag: bool
    method: str = "dopri8"  # an adaptive solver (`ADAPTIVE_SOLVERS`)


class _Lane(eqx.Module):
    body: Rattleback
    base: AbstractExcitation
    dtmax: jax.Array


class _Shared(eqx.Module):
    drag: typing.Any
    y0: jax.Array
    ts: jax.Array
    rtol: jax.Array
    atol: jax.Array
    g: jax.Array


def _spin(t, y, model):
    return spin_rate(y)


def _lane(cfg: _Cfg, lane: _Lane, shared: _Shared, _=None) -> dict:
    """One body of the bank on one base: its spin at the read-out times, and the spin of the
    error estimate's companion run (256x looser tolerances, twice the largest step;
    `rattlejax._accuracy`)."""
    model = Model(lane.body, lane.base, shared.drag if cfg.has_drag else None, shared.g)

    def run(stepping):
        return integrate(
            shared.y0,
            t1=shared.ts[-1],
            args=model,
            stepping=stepping,
            ts=shared.ts,
            save_fn=_spin,
            max_steps=cfg.max_steps,
        )

    stepping = Adaptive(shared.rtol, shared.atol, lane.dtmax, ADAPTIVE_SOLVERS[cfg.method]())
    out = run(stepping)
    companion = run(companion_stepping(stepping))
    ok = out.status == SUCCESSFUL
    return dict(
        spin=jnp.where(ok, out.ys, jnp.nan), spin_companion=jnp.where(ok, companion.ys, jnp.nan), status=out.status
    )


def _plan(**stepping):
    """The checked stepping options of a bank's solve (adaptive only)."""
    return plan_stepping("sensor", **stepping)


def _run(array, bodies, bases, dtmax, dims, coords, *, drag, tilt, ts, plan, fmax):
    """Every (base, body) lane on the lane runner, as a Dataset on `dims` + (t_read,).
    `dtmax`: each lane's largest step from `plan.dtmax_periods` (s), capped here by
    `plan.dt_max`; `fmax`: the highest forcing frequency (Hz) for the default step limit."""
    rtol, atol = plan.rtol, plan.atol
    if plan.dt_max is not None:
        dtmax = np.minimum(dtmax, plan.dt_max)
    max_steps = plan.step_limit(float(np.max(ts)), fmax, "sensor bank")
    import xarray as xr

    from . import _io

    n = int(np.shape(dtmax)[0])
    f = lambda x: jnp.asarray(x, jnp.float64)  # noqa: E731
    shared = _Shared(drag, upright_state(tilt), f(ts), f(rtol), f(atol), f(array.g))
    flat, _ = run_lanes(
        _lane,
        _Cfg(int(max_steps), drag is not None, plan.method),
        _Lane(bodies, bases, np.asarray(dtmax)),
        shared,
        n_lanes=n,
        cost=-np.asarray(dtmax),
        progress=False,
        desc="sensor",
    )
    shape = tuple(len(coords[d]) for d in dims)
    status = flat["status"].reshape(shape)
    spin_error = estimate(flat["spin"], flat["spin_companion"], plan.core).reshape(shape + (ts.size,))
    ds = xr.Dataset(
        {
            "spin": (
                dims + ("t_read",),
                flat["spin"].reshape(shape + (ts.size,)),
                {"units": "rad/s", "long_name": "spin rate n = -w.u at the read-out time"},
            ),
            "spin_error": (
                dims + ("t_read",),
                spin_error,
                {
                    "units": "rad/s",
                    "long_name": "estimated |error| of spin (global, from a companion run; rattlejax._accuracy)",
                },
            ),
            "status": (dims, status, _io.status_attrs()),
            "failed": (dims, status != SUCCESSFUL, {"long_name": "lane failed; its spin is NaN"}),
        },
        coords={
            **coords,
            "t_read": ("t_read", ts, {"units": "s", "long_name": "read-out time"}),
            "resonance_hz": (
                "body",
                np.asarray(array.resonances_hz),
                {"units": "Hz", "long_name": "predicted spin resonance of the body"},
            ),
        },
        attrs={"g": float(array.g), "tilt": list(map(float, tilt))},
    )
    _io.finish_batch_dataset(
        ds,
        plan=plan,
        max_steps=max_steps,
        drag=drag,
        executor=None,
        devices=None,
        title="rattlejax sensor bank: spin of every rattleback of a bank at its read-out times",
        source="rattlejax sensor bank (array_response / read_sensor_array)",
    )
    if "freq" in ds.coords:
        ds["freq"].attrs.update(units="Hz", long_name="base frequency")
    return ds


def _check_array(array) -> None:
    if not isinstance(array, SensorArray):
        raise TypeError(
            f"array must be a rattlejax.SensorArray (from design_sensor_array or sensor_array_from_bodies), "
            f"got {type(array).__name__}"
        )


def array_response(
    array: SensorArray,
    freq_hz: ArrayLike,
    *,
    accel_amplitude: float,
    t_read: ArrayLike,
    drag: AbstractDissipation | None = None,
    tilt=PAPER_TILT,
    method: str = "auto",
    tol: float | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    dtmax_periods: float = 0.1,
    max_steps: int | None = None,
    steps_per_period: float | None = None,
    dt_max: float | None = None,
) -> xr.Dataset:
    """Spin of every rattleback of the bank under sinusoidal bases, at the read-out times.

    One vmapped solve over all (frequency, body) lanes, from rest at the initial
    `tilt` (default the paper's), each body on its own platform moving as
    $A\\cos(2\\pi f t)$.

    **Arguments:**

    - `array`: a `SensorArray`.
    - `freq_hz`: base frequencies (Hz), 1-D (or scalar).
    - `accel_amplitude`: base acceleration amplitude (m/s^2, below g).
    - `t_read`: read-out time(s) (s), increasing.
    - `drag`: dissipation (default none, the conservative model).
    - `tilt`: initial tilt $(u_1, u_2)$ of `upright_state` (default the paper's
        (0.02, 0.02); `DETECTION_TILT` for detection studies).
    - `method`, `tol`, `rtol`, `atol`, `dtmax_periods`, `max_steps`, `steps_per_period`,
        `dt_max`: the stepping options every batch function takes (docs/sweeps.md); a
        bank runs an adaptive method (`"auto"` = `"dopri8"`), `tol` is refused.

    **Returns:**

    An `xarray.Dataset` with `spin` (rad/s) on dims `(freq, body, t_read)` (NaN on a
    failed lane), `status` and `failed` on `(freq, body)`, and each body's
    `resonance_hz`.

    **Raises:**

    `ValueError` for bad frequencies, amplitude or times.
    """
    _check_array(array)
    plan = _plan(
        method=method,
        tol=tol,
        rtol=rtol,
        atol=atol,
        dtmax_periods=dtmax_periods,
        max_steps=max_steps,
        steps_per_period=steps_per_period,
        dt_max=dt_max,
    )
    f = np.atleast_1d(np.asarray(freq_hz, dtype=np.float64))
    if f.ndim != 1 or not np.all(np.isfinite(f) & (f > 0)):
        raise ValueError(f"freq_hz must be > 0 Hz, got {freq_hz!r}")
    A = float(as_real("accel_amplitude", accel_amplitude, "m/s^2"))  # pyright: ignore[reportArgumentType]
    check_finite("accel_amplitude", A, "m/s^2")
    check_below_g("accel_amplitude", A, array.g)
    ts = check_read_times(t_read)
    K = array.size
    nf = f.size
    bodies = jax.tree_util.tree_map(lambda x: np.tile(np.asarray(x), (nf,) + (1,) * (np.ndim(x) - 1)), array.bodies)
    ff = np.repeat(f, K)
    bases = Sinusoid(np.full(nf * K, A), ff, np.zeros(nf * K))
    return _run(
        array,
        bodies,
        bases,
        plan.dtmax_periods / ff,
        ("freq", "body"),
        {"freq": f, "body": np.arange(K)},
        drag=drag,
        tilt=tilt,
        ts=ts,
        plan=plan,
        fmax=float(f.max()),
    )


def read_array(
    array: SensorArray,
    base: AbstractExcitation,
    *,
    t_read: ArrayLike,
    drag: AbstractDissipation | None = None,
    tilt=PAPER_TILT,
    method: str = "auto",
    tol: float | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    dtmax_periods: float = 0.1,
    max_steps: int | None = None,
    steps_per_period: float | None = None,
    dt_max: float | None = None,
) -> xr.Dataset:
    """Spin of every rattleback of the bank under one base excitation (any waveform).

    **Arguments:**

    - `array`: a `SensorArray`; `base`: any `AbstractExcitation` (peak below g).
    - `t_read`: read-out time(s) (s).
    - `tilt`: initial tilt (default the paper's (0.02, 0.02)).
    - the stepping options as in `array_response`: the largest step is `dtmax_periods` of
        the base's shortest period (and at most `dt_max` s).

    **Returns:**

    An `xarray.Dataset` with `spin` (rad/s) on `(body, t_read)`, `status` and `failed`
    on `body`.
    """
    _check_array(array)
    ts = check_read_times(t_read)
    check_excitation(base, g=None)
    check_below_g("base.peak_accel()", base.peak_accel(), array.g)
    plan = _plan(
        method=method,
        tol=tol,
        rtol=rtol,
        atol=atol,
        dtmax_periods=dtmax_periods,
        max_steps=max_steps,
        steps_per_period=steps_per_period,
        dt_max=dt_max,
    )
    dtmax = default_dtmax(base, plan.dtmax_periods)
    K = array.size
    bases = jax.tree_util.tree_map(lambda x: np.broadcast_to(np.asarray(x), (K,) + np.shape(x)), base)
    bodies = jax.tree_util.tree_map(np.asarray, array.bodies)
    return _run(
        array,
        bodies,
        bases,
        np.full(K, dtmax),
        ("body",),
        {"body": np.arange(K)},
        drag=drag,
        tilt=tilt,
        ts=ts,
        plan=plan,
        fmax=plan.dtmax_periods / dtmax if np.isfinite(dtmax) and dtmax > 0 else 0.0,
    )


class FrequencyEstimate(eqx.Module):
    """The bank's estimate of the base frequency.

    **Fields:**

    - `freq_hz`: estimated base frequency (Hz); NaN when nothing was detected.
    - `detected`: whether any rattleback's response exceeded the threshold.
    - `index`: index of the rattleback with the largest normalised response.
    - `score`: normalised responses $|n_k - n^0_k|/f_k$ (rad/s per Hz), shape (K,).
    """

    freq_hz: float
    detected: bool
    index: int
    score: np.ndarray


def estimate_frequency(
    array: SensorArray,
    spins: ArrayLike,
    *,
    threshold: float = 1.0,
    bias: float = 1.0,
    baseline: ArrayLike | None = None,
) -> FrequencyEstimate:
    r"""Estimate the base frequency from the bank's spin rates at one read-out time.

    The response of body k is $r_k = n_k - n^0_k$, its spin minus its spin at the
    same time with the platform at rest (`baseline`, from the same initial state;
    zero when not given). A body *detects* when $|r_k|$ exceeds `threshold` rad/s; with
    no detection the estimate is NaN. The baseline matters: from the paper's initial
    tilt a conservative rattleback spins at about 2 rad/s with no base motion at all
    (the rattleback effect), so an absolute threshold of 1 rad/s "detects" any
    amplitude. The score of body k is $|r_k|/f_k$ (spin scales like frequency for
    similar bodies). The estimate is the resonance of the best-scoring body, refined by
    a parabola through $\log$ score against $\log f_k$ at it and its two neighbours
    (kept inside the neighbours' resonances).

    **Arguments:**

    - `array`: the `SensorArray`.
    - `spins`: spin rates (rad/s) of its K bodies, shape (K,).
    - `threshold`: detection threshold on $|n - n^0|$ (rad/s, > 0).
    - `bias`: ratio (frequency of fastest spin-up)/(predicted resonance) of the bank's
        bodies, multiplied into the estimate; 1 trusts `predicted_resonance_hz`, and
        `calibrate_bias` measures it (about 0.90 for paper-I at 3 m/s^2, 5 s).
    - `baseline`: spins (rad/s) of the same bodies at the same time without base
        motion, shape (K,) (`baseline_spins`), or `None` for zero.

    **Returns:**

    A `FrequencyEstimate`.

    **Raises:**

    `ValueError` for a wrong shape or a non-positive threshold.
    """
    n = np.asarray(spins, dtype=np.float64)
    f = np.asarray(array.resonances_hz)
    if n.shape != f.shape:
        raise ValueError(f"spins must have shape ({f.size},), one per rattleback, got {n.shape}")
    if baseline is not None:
        n0 = np.asarray(baseline, dtype=np.float64)
        if n0.shape != f.shape:
            raise ValueError(f"baseline must have shape ({f.size},), one per rattleback, got {n0.shape}")
        n = n - n0
    if not (np.isfinite(threshold) and threshold > 0):
        raise ValueError(f"threshold must be > 0 rad/s, got {threshold!r}")
    score = np.abs(n) / f
    if not np.any(np.isfinite(score)) or not np.nanmax(np.abs(n)) > threshold:
        k = int(np.nanargmax(score)) if np.any(np.isfinite(score)) else 0
        return FrequencyEstimate(float("nan"), False, k, score)
    k = int(np.nanargmax(score))
    est = f[k]
    if 0 < k < f.size - 1 and np.all(score[k - 1 : k + 2] > 0):
        x = np.log(f[k - 1 : k + 2])
        y = np.log(score[k - 1 : k + 2])
        c2, c1, _ = np.polyfit(x, y, 2)
        if c2 < 0:
            est = float(np.exp(np.clip(-c1 / (2 * c2), x[0], x[2])))
    return FrequencyEstimate(float(est) * float(bias), True, k, score)


def baseline_spins(
    array: SensorArray,
    *,
    t_read: ArrayLike,
    tilt=PAPER_TILT,
    drag: AbstractDissipation | None = None,
    method: str = "auto",
    tol: float | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    dtmax_periods: float = 0.1,
    max_steps: int | None = None,
    steps_per_period: float | None = None,
    dt_max: float | None = None,
) -> np.ndarray:
    """Spin of every rattleback of the bank with the platform at rest (the detection baseline).

    The same solve as `read_array` (one compile shared with it for a `Sinusoid` base)
    with zero amplitude; the largest step is a tenth of the period of the bank's
    highest resonance.

    **Arguments:** as in `array_response` (`tilt` the initial tilt).

    **Returns:**

    Spin rates (rad/s), shape (K, n_times), NaN on a failed lane.
    """
    fmax = float(np.max(np.asarray(array.resonances_hz)))
    ds = read_array(
        array,
        Sinusoid(0.0, fmax),
        t_read=t_read,
        drag=drag,
        tilt=tilt,
        method=method,
        tol=tol,
        rtol=rtol,
        atol=atol,
        dtmax_periods=dtmax_periods,
        max_steps=max_steps,
        steps_per_period=steps_per_period,
        dt_max=dt_max,
    )
    return ds["spin"].values


def calibrate_bias(
    array: SensorArray,
    *,
    accel_amplitude: float,
    t_read: float,
    n_scan: int = 25,
    span: tuple[float, float] = (0.8, 1.1),
    drag: AbstractDissipation | None = None,
) -> float:
    """Ratio of the base frequency of fastest spin-up to the predicted resonance, for the bank's middle body.

    Scans the middle body over `span` x its resonance (one vmapped solve, `n_scan`
    lanes), takes the frequency of largest |spin| at `t_read` refined by a parabola,
    and divides by the resonance. For similar bodies the ratio is the same for every
    body only at equal dimensionless read-out time; the middle body's is used.

    **Returns:**

    The ratio (dimensionless), to pass as `estimate_frequency(..., bias=...)`.
    """
    if not (isinstance(n_scan, int) and n_scan >= 3):
        raise ValueError(f"n_scan must be an int >= 3, got {n_scan!r}")
    k = array.size // 2
    mid = SensorArray(
        jax.tree_util.tree_map(lambda x: x[k : k + 1], array.bodies), array.resonances_hz[k : k + 1], array.g
    )
    f0 = float(array.resonances_hz[k])
    fs = f0 * np.linspace(span[0], span[1], n_scan)
    n = array_response(mid, fs, accel_amplitude=accel_amplitude, t_read=[t_read], drag=drag)["spin"].values
    y = np.abs(n[:, 0, 0])
    j = int(np.clip(np.nanargmax(y), 1, n_scan - 2))
    c2, c1, _ = np.polyfit(fs[j - 1 : j + 2], y[j - 1 : j + 2], 2)
    fpk = -c1 / (2 * c2) if c2 < 0 else fs[j]
    return float(np.clip(fpk, fs[j - 1], fs[j + 1]) / f0)


def _min_detected(amps, det):
    """Smallest scanned amplitude from which every larger scanned amplitude detects (NaN if none)."""
    order = np.argsort(amps)
    a, d = amps[order], det[order]
    out = np.nan
    for i in range(a.size - 1, -1, -1):
        if not d[i]:
            break
        out = a[i]
    return out


def characterise(
    f_lo: float,
    f_hi: float,
    K_values,
    *,
    accel_amplitudes,
    t_read,
    n_test: int = 12,
    threshold: float = 1.0,
    reference: Rattleback | None = None,
    drag: AbstractDissipation | None = None,
    tilt=PAPER_TILT,
    method: str = "auto",
    tol: float | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    dtmax_periods: float = 0.1,
    max_steps: int | None = None,
    steps_per_period: float | None = None,
    dt_max: float | None = None,
    bias: float = 1.0,
    array_method: str = "scaled",
    design_options: dict | None = None,
):
    r"""Estimation error and smallest detected amplitude of designed banks, vs K, amplitude and read-out time.

    For each K a bank is designed over [f_lo, f_hi] (`design_array`, `array_method`), shaken at
    `n_test` frequencies spread over the band (log-uniform, offset by half a cell from
    the band edges, so they fall between resonances), and read at every `t_read`.
    Detection is relative to the zero-amplitude baseline from the same initial state
    (`baseline_spins`, see `estimate_frequency`); `bias` is passed to `estimate_frequency`.

    **Arguments:**

    - `f_lo`, `f_hi`: band (Hz); `K_values`: bank sizes (ints >= 1).
    - `accel_amplitudes`: base amplitudes (m/s^2, in (0, g)); scan them densely to
        resolve the smallest detected amplitude.
    - `t_read`: read-out times (s); `n_test`: test frequencies.
    - `threshold`: detection threshold on $|n - n^0|$ (rad/s).
    - `reference`, `design_options`: as in `design_array`; `array_method`: its `method`
        (`"scaled"` or `"design"`).
    - `drag`, `tilt`, and the stepping options (`method`, `tol`, `rtol`, `atol`,
        `dtmax_periods`, `max_steps`, `steps_per_period`, `dt_max`): as in
        `array_response`; `bias`: as in `estimate_frequency`.

    **Returns:**

    An `xarray.Dataset` on dims `(K, accel_amplitude, t_read, test_freq_hz)` with
    `estimate_hz`, `error_hz`, `rel_error` (|error|/f), `detected`; on `(K, t_read,
    test_freq_hz)` `min_detected_accel` (m/s^2: the smallest scanned amplitude from
    which every larger scanned amplitude is detected at that frequency, NaN if the
    largest is not); on `(K, t_read)` `band_min_detected_accel` (m/s^2: the same for
    all test frequencies at once, the amplitude the bank detects anywhere in its band)
    and `baseline_max_spin` (largest $|n^0_k|$, rad/s); per K `spacing` (relative
    resonance spacing $(f_{hi}/f_{lo})^{1/(K-1)} - 1$).

    **Raises:**

    `ValueError` for K < 1, bad amplitudes, times or band (before any solve).
    """
    import xarray as xr

    Ks = [k for k in np.atleast_1d(K_values).tolist()]
    for k in Ks:
        _check_k(k)
    amps = np.atleast_1d(np.asarray(accel_amplitudes, dtype=np.float64))
    if amps.ndim != 1 or not np.all(np.isfinite(amps) & (amps > 0) & (amps < G)):
        raise ValueError(f"accel_amplitudes must be in (0, {G}) m/s^2, got {accel_amplitudes!r}")
    ts = check_read_times(t_read)
    if not (isinstance(n_test, int) and n_test >= 1):
        raise ValueError(f"n_test must be an int >= 1, got {n_test!r}")
    if method in ("scaled", "design"):
        raise ValueError(
            f"method = {method!r} is the solver (a stepping option, as in every batch function); the bank's "
            f"design method is array_method={method!r}"
        )
    stepping = dict(
        method=method,
        tol=tol,
        rtol=rtol,
        atol=atol,
        dtmax_periods=dtmax_periods,
        max_steps=max_steps,
        steps_per_period=steps_per_period,
        dt_max=dt_max,
    )
    _plan(**stepping)  # checked before any solve
    u = (np.arange(n_test) + 0.5) / n_test
    ftest = f_lo * (f_hi / f_lo) ** u
    shape = (len(Ks), amps.size, ts.size, n_test)
    est = np.full(shape, np.nan)
    det = np.zeros(shape, bool)
    base_max = np.full((len(Ks), ts.size), np.nan)
    for i, K in enumerate(Ks):
        arr = design_array(f_lo, f_hi, K, reference=reference, method=array_method, design_options=design_options)
        n0 = baseline_spins(arr, t_read=ts, drag=drag, tilt=tilt, **stepping)
        base_max[i] = np.nanmax(np.abs(n0), axis=0)
        for j, A in enumerate(amps):
            n = array_response(arr, ftest, accel_amplitude=A, t_read=ts, drag=drag, tilt=tilt, **stepping)[
                "spin"
            ].values
            for it in range(ts.size):
                for q in range(n_test):
                    e = estimate_frequency(arr, n[q, :, it], threshold=threshold, bias=bias, baseline=n0[:, it])
                    est[i, j, it, q] = e.freq_hz
                    det[i, j, it, q] = e.detected
    mind = np.full((len(Ks), ts.size, n_test), np.nan)
    band = np.full((len(Ks), ts.size), np.nan)
    for i in range(len(Ks)):
        for it in range(ts.size):
            for q in range(n_test):
                mind[i, it, q] = _min_detected(amps, det[i, :, it, q])
            band[i, it] = _min_detected(amps, det[i, :, it, :].all(axis=-1))
    err = est - ftest
    spacing = np.array([(f_hi / f_lo) ** (1 / (K - 1)) - 1 if K > 1 else np.inf for K in Ks])
    dims = ("K", "accel_amplitude", "t_read", "test_freq_hz")
    return xr.Dataset(
        {
            "estimate_hz": (dims, est),
            "error_hz": (dims, err),
            "rel_error": (dims, np.abs(err) / ftest),
            "detected": (dims, det),
            "min_detected_accel": (("K", "t_read", "test_freq_hz"), mind, {"units": "m/s^2"}),
            "band_min_detected_accel": (("K", "t_read"), band, {"units": "m/s^2"}),
            "baseline_max_spin": (("K", "t_read"), base_max, {"units": "rad/s"}),
            "spacing": (("K",), spacing),
        },
        coords={"K": Ks, "accel_amplitude": amps, "t_read": ts, "test_freq_hz": ftest},
        attrs={
            "f_lo_hz": float(f_lo),
            "f_hi_hz": float(f_hi),
            "threshold_rad_s": float(threshold),
            "tilt": list(map(float, tilt)),
            "array_method": array_method,
            "method": method,
            "detection": "|n - n0| > threshold, n0 the zero-amplitude spin from the same initial state",
        },
    )


# Public names (rattlejax.<name>), clearer outside this module.
design_sensor_array = design_array
sensor_array_from_bodies = from_bodies
read_sensor_array = read_array
characterise_sensor = characterise
sensor_baseline_spins = baseline_spins
