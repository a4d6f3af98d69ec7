r"""How accurate a lane is: the global error estimate, the refinement rule and sensitivity.

Every sweep lane is integrated twice in the same compiled program: at its step count $n$
(the reported solution) and at $n/2$ (a companion on every second grid point's step size).
For a method of order $p$ the global error of the finer solution is, in the asymptotic
range, $|y_n - y_{n/2}| / (2^p - 1)$ (Richardson). This dynamics leaves the asymptotic range
early near its spin resonance (the amplification of a step error depends on the step
itself), so the estimate uses an *effective* order below the nominal one
(`ESTIMATE_ORDER`: 5 for Dopri8), measured to bound the actual error on bodies that are not
presets (docs/accuracy.md). Adaptive lanes pair their tolerances with 256x looser ones and a
doubled largest step, whose error is at least 32x larger on both the tolerance- and the
step-limited side, so the same formula bounds them.

A lane whose estimate exceeds `tol` is run again with more steps (`refine_factor`) up to
`MAX_STEPS_PER_PERIOD`; in that pass the companion run carries a forward-mode tangent
(`jax.jvp`), whose growth over the lane gives a finite-time Lyapunov exponent. Where an
initial perturbation of `SENSITIVE_DELTA` (the accuracy of a tight float64 reference)
grows past `tol`, the spin at $t_1$ is not computable to `tol` in float64 at all: the lane is
*sensitive*, and only a time average (`window=`) is well defined there.

Pure numpy (host side): nothing here is traced.
"""

from __future__ import annotations

import typing

import equinox as eqx
import numpy as np

from ._integrate import _code, enumeration_codes

#: Effective order used by the error estimate (the nominal orders are 4, 5, 5, 8). For
#: Dopri8, 5 bounds the actual error at t = 10-20 s within 0.5 x tol on four bodies x four
#: (amplitude, horizon) regimes x eight frequencies near resonance, where the nominal 8
#: underestimates it up to 7x (docs/accuracy.md).
ESTIMATE_ORDER = {"rk4": 3, "tsit5": 4, "dopri5": 4, "dopri8": 5}

#: The companion run of a fixed-step lane takes `1 / COARSE_RATIO` of its steps.
COARSE_RATIO = 2

#: The companion of an adaptive lane: tolerances times this, largest step times `COARSE_RATIO`.
ADAPTIVE_COARSE_TOL = 256.0

#: Refinement stops at this many steps per period (fixed-step lanes) ...
MAX_STEPS_PER_PERIOD = 128.0
#: ... or this relative tolerance (adaptive lanes) ...
MIN_RTOL = 1e-13
#: ... or after this many rounds.
MAX_ROUNDS = 4

#: A perturbation of this size (the accuracy of a tight float64 reference: rtol 1e-12-1e-13
#: Dopri8) that grows past `tol` by the lane's end makes the lane sensitive.
SENSITIVE_DELTA = 5e-11

#: A sensitive lane with `window=` is run again from this many initial states in all (itself
#: and `ENSEMBLE_SIZE - 1` perturbed copies) ...
ENSEMBLE_SIZE = 8
#: ... whose tilt components (u1, u2) are moved by this times a standard normal (rad), the
#: direction then renormalised. Far below any tilt a body is placed with, and large enough
#: that the copies part before a window that starts a few seconds in.
ENSEMBLE_DELTA = 1e-6

#: Paper-I, 3 m/s^2, t = 10 s: the largest error estimate over 0.5-38 Hz (1024 lanes) at 8
#: steps per period of fixed-step Dopri8 (rad/s, measured at 9.2: 4.4e-6); it falls as (8/s)^8.
_AUTO_EST_AT_8 = 1.35e-5
#: `method="auto"` aims its first guess at this fraction of `tol`.
_AUTO_SAFETY = 1.0
#: Fewest steps per period of the first guess (the companion then has 2.3, the coarsest
#: density at which the estimate was verified).
_AUTO_MIN_SPP = 4.6


class Accuracy(eqx.Enumeration):
    """What a lane's error estimate says about `tol` (the dataset's `accuracy` variable)."""

    met = "the estimated error of the spin is within tol"
    not_met = (
        "the estimated error exceeds tol at the refinement limit (MAX_STEPS_PER_PERIOD steps per period, "
        "or MIN_RTOL): loosen tol, or pass steps_per_period / rtol yourself"
    )
    sensitive = (
        "the spin at t1 depends sensitively on the initial state (see lyapunov): no float64 integration "
        "gives it to tol; with window= the spin is the mean over an ensemble of perturbed initial states "
        "and spin_error its standard error (spin_spread: one run's spread)"
    )
    unchecked = "no tol given: the estimate is reported, not checked"
    not_estimated = "no estimate: the lane failed or was not computed (see status)"


#: Integer code -> (name, message) of every `Accuracy`, as stored in a dataset's `accuracy`.
ACCURACY_CODES = enumeration_codes(Accuracy)
ACCURACY_MEANINGS = {code: msg for code, (_, msg) in ACCURACY_CODES.items()}
MET = _code(Accuracy.met)
NOT_MET = _code(Accuracy.not_met)
SENSITIVE = _code(Accuracy.sensitive)
UNCHECKED = _code(Accuracy.unchecked)
NOT_ESTIMATED = _code(Accuracy.not_estimated)


def companion_stepping(stepping):
    """The stepping of a lane's error-estimate companion: `Fixed` with `1 / COARSE_RATIO` of
    the steps (and of the loop length), or `Adaptive` with `ADAPTIVE_COARSE_TOL` times the
    tolerances and `COARSE_RATIO` times the largest step (traced inside the lane program)."""
    from ._integrate import Adaptive, Fixed

    if isinstance(stepping, Fixed):
        n_loop = None if stepping.n_loop is None else stepping.n_loop // COARSE_RATIO
        return Fixed(stepping.n_steps // COARSE_RATIO, stepping.method, n_loop)
    return Adaptive(
        stepping.rtol * ADAPTIVE_COARSE_TOL,
        stepping.atol * ADAPTIVE_COARSE_TOL,
        stepping.dtmax * COARSE_RATIO,
        stepping.solver,
        stepping.norm,
    )


def auto_steps_per_period(tol: float) -> float:
    r"""Steps per period of `sweep(method="auto", tol=tol)`'s first guess (fixed-step Dopri8).

    From the largest estimate on the paper-I sweep (0.5-38 Hz, 3 m/s^2, 10 s),
    $\hat e(s) \approx 1.35\times10^{-5}\,(8/s)^8$ rad/s at $s$ steps per period, aimed at
    `tol`, and at least 4.6. It is a
    first guess only: each lane's own estimate decides, and refines it where needed.
    """
    s = 8.0 * (_AUTO_SAFETY * _AUTO_EST_AT_8 / float(tol)) ** (1 / 8)
    return float(np.clip(s, _AUTO_MIN_SPP, MAX_STEPS_PER_PERIOD))


def estimate(fine, coarse, method: str):
    """Estimated |error| of `fine` from its companion `coarse` (numpy arrays; NaN where either
    is not finite: that lane has no estimate)."""
    p = ESTIMATE_ORDER[method]
    fine = np.asarray(fine, np.float64)
    coarse = np.asarray(coarse, np.float64)
    with np.errstate(invalid="ignore"):
        return np.abs(fine - coarse) / (COARSE_RATIO**p - 1.0)


def refine_factor(err, tol: float, method: str):
    """Factor on the step count (or its inverse on rtol) for the next round: enough for
    the estimate to fall to `tol / 2` at the effective order, between 1.5 and 4."""
    p = ESTIMATE_ORDER[method]
    with np.errstate(divide="ignore", invalid="ignore"):
        k = (2.0 * np.asarray(err) / tol) ** (1.0 / p)
    return np.clip(np.where(np.isfinite(k), k, 4.0), 1.5, 4.0)


def perturbed_states(y0, lane_ids):
    """`ENSEMBLE_SIZE - 1` perturbed copies of each initial state in `y0` (shape (n, 6)):
    shape (n, ENSEMBLE_SIZE - 1, 6), the same for the same lane ids (seeded by them)."""
    y0 = np.asarray(y0, np.float64)
    out = np.repeat(y0[:, None, :], ENSEMBLE_SIZE - 1, axis=1)
    for i, lane in enumerate(np.asarray(lane_ids)):
        rng = np.random.default_rng([20161, int(lane)])
        u = out[i, :, 3:].copy()
        u[:, :2] += ENSEMBLE_DELTA * rng.standard_normal((ENSEMBLE_SIZE - 1, 2))
        out[i, :, 3:] = u / np.linalg.norm(u, axis=1, keepdims=True)
    return out


def ensemble_summary(members):
    """`(mean, standard error, spread)` over the last axis of `members` (the window means of
    one lane's ensemble): the spread is the sample standard deviation, the error spread /
    sqrt(n); NaN where a member failed."""
    m = np.asarray(members, np.float64)
    n = m.shape[-1]
    with np.errstate(invalid="ignore"):
        spread = np.std(m, axis=-1, ddof=1)
        return np.mean(m, axis=-1), spread / np.sqrt(n), spread


def is_sensitive(log_growth, tol: float):
    """Whether a perturbation of `SENSITIVE_DELTA` grows past `tol` over the lane (NaN growth: no)."""
    g = np.asarray(log_growth, np.float64)
    with np.errstate(invalid="ignore"):
        return (np.isfinite(g) & (g + np.log(SENSITIVE_DELTA) >= np.log(tol))) | (g == np.inf)


class LaneAccuracy(typing.NamedTuple):
    """Per-lane accuracy of a sweep (flat lane order)."""

    error: np.ndarray  # estimated |error| of the reported spin (rad/s)
    code: np.ndarray  # `Accuracy` code
    lyapunov: np.ndarray  # finite-time Lyapunov exponent (1/s), NaN where not computed
    refinements: np.ndarray  # rounds of refinement the lane took
    spread: np.ndarray  # std of the window mean over the ensemble (sensitive windowed lanes), else NaN


def add_accuracy_variables(
    ds, acc: LaneAccuracy, batched: bool, B: int, F: int, body_dim: str, tol, has_window: bool = False
) -> None:
    """The accuracy variables of a sweep dataset (in place): `spin_error`, `accuracy`,
    `tol_met` (with `tol`), `sensitive`, `lyapunov`, `spin_spread` (with a window) and
    `refinements`."""
    shape = (B, F) if batched else (F,)
    dims = (body_dim, "freq") if batched else ("freq",)
    ds["spin_error"] = (dims, acc.error.reshape(shape))
    ds["spin_error"].attrs.update(
        units="rad/s",
        long_name="estimated |error| of spin (global, from a companion run at half the steps)",
    )
    ds["accuracy"] = (dims, acc.code.reshape(shape))
    ds["accuracy"].attrs.update(
        long_name="what the error estimate says about tol (flag_values / flag_meanings; rattlejax.Accuracy)",
        flag_values=np.array(sorted(ACCURACY_CODES), np.int32),
        flag_meanings=" ".join(ACCURACY_CODES[c][0] for c in sorted(ACCURACY_CODES)),
    )
    if tol is not None:
        ds["tol_met"] = (dims, (acc.code == MET).reshape(shape))
        ds["tol_met"].attrs.update(long_name=f"spin_error <= tol = {float(tol):g} rad/s")
    ds["sensitive"] = (dims, (acc.code == SENSITIVE).reshape(shape))
    ds["sensitive"].attrs.update(long_name="the spin at t1 is not computable to tol in float64 (see accuracy)")
    ds["lyapunov"] = (dims, acc.lyapunov.reshape(shape))
    ds["lyapunov"].attrs.update(
        units="1/s",
        long_name="finite-time Lyapunov exponent over [0, t1] (NaN: not computed; computed on refined lanes, "
        "or on all with lyapunov=True)",
    )
    if has_window:
        ds["spin_spread"] = (dims, acc.spread.reshape(shape))
        ds["spin_spread"].attrs.update(
            units="rad/s",
            long_name=f"sensitive lanes: standard deviation of the window mean over {ENSEMBLE_SIZE} perturbed "
            f"initial states (tilt moved by {ENSEMBLE_DELTA:g} rad; spin is their mean, spin_error its "
            "standard error); NaN elsewhere",
        )
    ds["refinements"] = (dims, acc.refinements.reshape(shape))
    ds["refinements"].attrs.update(long_name="rounds of refinement the lane took", units="1")
