r"""Inverse design: a rattleback whose spin resonance sits at a target frequency.

Two stages.

1. **Linear** (`design_for_resonance`): gradient descent with optax on the
   differentiable `predicted_resonance_hz` ($2 f_{coupled}$, paper eq. resonant) over
   the free parameters, multi-start and vmapped. Constraints hold *by construction*:
   the optimiser moves an unconstrained vector $z$, and a sequential map
   $z \mapsto$ parameters (`_decode`) sends every $z$ into the feasible set (boxes,
   ratio bounds, stable upright rest, $\delta\in(0,\pi/4)$, consistent inertia).
2. **Nonlinear** (`refine_simulated_peak`, or `stage="nonlinear"`): the simulated
   spin-vs-frequency curve peaks *below* $2 f_{coupled}$ (paper-I: 18.1 Hz simulated at
   3 m/s^2 against 20.13 Hz predicted). A smooth peak-location estimate (softmax-weighted
   mean frequency of the spin over a short vmapped diffrax sweep around the target) is
   differentiated through diffrax in forward mode (`diffrax.ForwardMode()` +
   `jax.jacfwd`) and driven to the target with `optax.clip_by_global_norm`.

Every design is checked by `verification_sweep`, an independent sweep
(`rattlejax.sweep`, Dopri8 at tight tolerances, a longer horizon and its own
frequency grid).

A design call returns a `DesignResult`: `.body` is the design of the stage asked for,
`.stages["linear"]` (a `LinearDesign`) and `.stages["nonlinear"]` (a `PeakDesign`, when
stage two ran) hold each stage's body, predicted resonance and simulated peak, and
`print(result)` says which stage `.body` is. Results are frozen.

Parameters (decode order): `a1, a2, h, a3, delta, mass, k1, k2, k3`. `h` is the
centre-of-mass offset `com_offset` (m); when free it is parametrised as the fraction
$h/a_3$. `k1, k2, k3` are the second-moment fractions $k_j = \int x_j^2\,dm / (M a_j^2)$
of the "free principal moments" body model ($I_{11} = M(k_2a_2^2 + k_3a_3^2)$ and
cyclically), which satisfy the triangle inequalities for any $k_j \ge 0$; a
homogeneous solid ellipsoid has $k_j = 1/5$.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
from collections.abc import Mapping, Sequence

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from ._body import Rattleback
from ._constants import G
from ._dissipation import QuadraticDrag
from ._dynamics import Model, spin_rate
from ._excitation import Sinusoid
from ._integrate import SUCCESSFUL, Adaptive, integrate
from ._linear import mode_frequencies, predicted_resonance_hz, rest_eigenvalues
from ._presets import PRESETS
from ._simulate import upright_state
from ._stepping import plan_stepping
from ._sweep import sweep
from ._validate import check_body, check_model

PARAMS = ("a1", "a2", "h", "a3", "delta", "mass", "k1", "k2", "k3")
_IDX = {n: i for i, n in enumerate(PARAMS)}
_UNITS = {"a1": "m", "a2": "m", "a3": "m", "h": "m", "delta": "rad", "mass": "kg", "k1": "", "k2": "", "k3": ""}
_ALIASES = {"com_offset": "h", "density": "mass"}
_TINY = 1e-12


# ----------------------------------------------------------------------------------------
# Constraints
# ----------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class DesignConstraints:
    r"""Bounds that keep a design physical and buildable (SI units).

    **Fields:**

    - `a1`, `a2`, `a3`: (low, high) bounds of the semi-axes in m (default 1 mm to 0.5 m).
    - `delta`: (low, high) in rad, inside $(0, \pi/4)$ (default (0.005, pi/4 - 0.005)).
    - `h_frac`: (low, high) bounds of $h/a_3$, the centre-of-mass offset as a fraction
        of $a_3$ (default (-0.5, 0.5); the centre of mass stays inside the body).
    - `mass`: (low, high) in kg when `mass` is free (the linear prediction does not
        depend on the mass for either body model: every term scales with $M$).
    - `density`: kg/m^3 or `None`. When given, the body is a solid of that density,
        $M = \rho\,\tfrac43\pi a_1a_2a_3$, and `mass` cannot be free.
    - `stability_margin`: $m \ge 0$; upright rest is required to satisfy
        $a_1^2/a_3 \ge (1+m)(a_3-h)$ and $a_2^2/a_3 \ge (1+m)(a_3-h)$ (radii of
        curvature above the centre-of-mass height). Default 0.02.
    - `a2_over_a1`, `a3_over_a2`: optional (low, high) ratio bounds, or `None`.
    - `inertia`: `"solid"` (homogeneous solid ellipsoid, $I_{11} = M(a_2^2+a_3^2)/5$,
        the paper's model) or `"free"` (free principal moments through $k_1,k_2,k_3$,
        triangle inequalities by construction).
    - `k`: (low, high) bounds of each $k_j$ for `inertia="free"` (default (0.05, 0.5);
        a solid has 0.2, a thin shell 1/3).
    """

    a1: tuple[float, float] = (1e-3, 0.5)
    a2: tuple[float, float] = (1e-3, 0.5)
    a3: tuple[float, float] = (1e-3, 0.5)
    delta: tuple[float, float] = (0.005, math.pi / 4 - 0.005)
    h_frac: tuple[float, float] = (-0.5, 0.5)
    mass: tuple[float, float] = (1e-5, 100.0)
    density: float | None = None
    stability_margin: float = 0.02
    a2_over_a1: tuple[float, float] | None = None
    a3_over_a2: tuple[float, float] | None = None
    inertia: str = "solid"
    k: tuple[float, float] = (0.05, 0.5)

    def validate(self) -> None:
        """Raise `ValueError` naming a bound that is not a valid (low, high) pair."""

        def pair(name, v, lo_ok, hi_ok, rng):
            try:
                lo, hi = (float(x) for x in v)
            except (TypeError, ValueError):
                raise ValueError(f"constraints.{name} must be a (low, high) pair, got {v!r}") from None
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi and lo_ok(lo) and hi_ok(hi)):
                raise ValueError(f"constraints.{name} must satisfy {rng} with low < high, got {v!r}")

        for n in ("a1", "a2", "a3"):
            pair(n, getattr(self, n), lambda x: x > 0, lambda x: True, "0 < low < high (m)")
        pair("delta", self.delta, lambda x: x > 0, lambda x: x < math.pi / 4, "0 < low < high < pi/4 (rad)")
        pair("h_frac", self.h_frac, lambda x: x > -1, lambda x: x < 1, "-1 < low < high < 1")
        pair("mass", self.mass, lambda x: x > 0, lambda x: True, "0 < low < high (kg)")
        pair("k", self.k, lambda x: x > 0, lambda x: x <= 1, "0 < low < high <= 1")
        for n in ("a2_over_a1", "a3_over_a2"):
            if getattr(self, n) is not None:
                pair(n, getattr(self, n), lambda x: x > 0, lambda x: True, "0 < low < high")
        if not (math.isfinite(self.stability_margin) and self.stability_margin >= 0):
            raise ValueError(f"constraints.stability_margin must be >= 0, got {self.stability_margin!r}")
        if self.density is not None and not (math.isfinite(self.density) and self.density > 0):
            raise ValueError(f"constraints.density must be > 0 kg/m^3 or None, got {self.density!r}")
        if self.inertia not in ("solid", "free"):
            raise ValueError(f"constraints.inertia must be 'solid' or 'free', got {self.inertia!r}")

    def arrays(self) -> dict:
        """The numeric bounds as float64 arrays (traced, so new values do not recompile)."""
        inf = np.inf
        lo = np.array(
            [self.a1[0], self.a2[0], self.h_frac[0], self.a3[0], self.delta[0], self.mass[0]] + [self.k[0]] * 3
        )
        hi = np.array(
            [self.a1[1], self.a2[1], self.h_frac[1], self.a3[1], self.delta[1], self.mass[1]] + [self.k[1]] * 3
        )
        r21 = self.a2_over_a1 or (0.0, inf)
        r32 = self.a3_over_a2 or (0.0, inf)
        return dict(
            lo=jnp.asarray(lo),
            hi=jnp.asarray(hi),
            r21=jnp.asarray(r21, dtype=jnp.float64),
            r32=jnp.asarray(r32, dtype=jnp.float64),
            margin=jnp.asarray(self.stability_margin, dtype=jnp.float64),
            density=jnp.asarray(np.nan if self.density is None else self.density, dtype=jnp.float64),
        )


# Labels of the bounds that can define an interval in `_decode`, for the report.
_LABELS = {
    "box_lo": "lower box bound",
    "box_hi": "upper box bound",
    "ratio": "ratio bound",
    "stability": "stability bound (radius of curvature >= (1+margin) x centre-of-mass height)",
    "com_inside": "centre-of-mass bound (h/a3 within h_frac)",
}


def _times(r, v):
    """`r * v` for a bound `r` that may be +inf, without a NaN gradient (inf * 0)."""
    fin = jnp.isfinite(r)
    return jnp.where(fin, jnp.where(fin, r, 0.0) * v, jnp.inf)


def _pick(cands, mode):
    """Tightest candidate (max for lower bounds, min for upper) and its index."""
    c = jnp.stack([jnp.asarray(x, jnp.float64) for x in cands])
    i = jnp.argmax(c) if mode == "max" else jnp.argmin(c)
    return c[i], i


def _decode(z, base, free: tuple, cons: dict, density_mode: bool):
    r"""Map unconstrained `z` (one entry per free parameter) to feasible parameters.

    Parameters are determined in the order of `PARAMS`. Each free parameter's interval is
    its box intersected with the ratio bounds against parameters already known and with
    the stability bound assuming the *later* free parameters at their most favourable
    box values; the stability condition $\min(a_1,a_2)^2 \ge (1+m)\,a_3\,(a_3-h)$ is
    monotone in every variable, so the later ones can always complete a feasible design
    when the box allows one at all. A value is $x = L + (U-L)\,\sigma(z)$ (for the
    semi-axes and the mass in log space).

    **Returns:**

    `(x, L, U, Li, Ui)`: the 9 parameters (`h` in m), the interval of each parameter
    and the label indices of the bounds that set it (see `_BOUND_NAMES`).
    """
    lo, hi, r21, r32 = cons["lo"], cons["hi"], cons["r21"], cons["r32"]
    m1 = 1.0 + cons["margin"]
    vals = {n: base[_IDX[n]] for n in PARAMS}
    later = set(free)
    L = {}
    U = {}
    Li = {}
    Ui = {}
    zi = {n: z[k] for k, n in enumerate(free)}

    def com_lo_fixed_h():
        # a3 bound that keeps a fixed h inside h_frac: h/a3 <= s_hi (h > 0), h/a3 >= s_lo (h < 0)
        h = vals["h"]
        return jnp.where(h > 0, h / hi[_IDX["h"]], jnp.where(h < 0, h / lo[_IDX["h"]], 0.0))

    def a3_min_later():
        if "a3" not in later:
            return vals["a3"]
        if "h" in free:
            return lo[_IDX["a3"]]
        return jnp.maximum(lo[_IDX["a3"]], com_lo_fixed_h())

    def c_of(a3):
        # centre-of-mass height for a given a3: h free (later) -> best case s_hi
        if "h" in later:
            return a3 * (1.0 - hi[_IDX["h"]])
        return jnp.maximum(a3 - vals["h"], 0.0)

    inf = jnp.inf
    for n in PARAMS:
        if n not in free:
            later.discard(n)
            continue
        i = _IDX[n]
        later.discard(n)
        if n == "a1":
            a3 = a3_min_later()
            stab = jnp.sqrt(m1 * a3 * c_of(a3))
            a2_known = "a2" not in free
            # a2 known: a2/r21_hi <= a1 <= a2/r21_lo; a2 later: its box and stability
            # bounds must stay reachable through the ratio.
            a2_ref_lo = jnp.where(a2_known, vals["a2"], jnp.maximum(lo[_IDX["a2"]], stab))
            a2_ref_hi = jnp.where(a2_known, vals["a2"], hi[_IDX["a2"]])
            lcands = [lo[i], a2_ref_lo / r21[1], stab]
            ucands = [hi[i], jnp.where(r21[0] > 0, a2_ref_hi / jnp.maximum(r21[0], _TINY), inf)]
            llab = [0, 2, 3]
            ulab = [1, 2]
        elif n == "a2":
            a3 = a3_min_later()
            stab = jnp.sqrt(m1 * a3 * c_of(a3))
            a3_known = "a3" not in free
            a3_ref_lo = jnp.where(a3_known, vals["a3"], lo[_IDX["a3"]])
            a3_ref_hi = jnp.where(a3_known, vals["a3"], hi[_IDX["a3"]])
            lcands = [lo[i], r21[0] * vals["a1"], stab, a3_ref_lo / r32[1]]
            ucands = [
                hi[i],
                _times(r21[1], vals["a1"]),
                jnp.where(r32[0] > 0, a3_ref_hi / jnp.maximum(r32[0], _TINY), inf),
            ]
            llab = [0, 2, 3, 2]
            ulab = [1, 2, 2]
        elif n == "h":
            # fraction s = h/a3; stability: s >= 1 - min(a1,a2)^2 / ((1+m) a3^2)
            a3 = a3_min_later()
            m12 = jnp.minimum(vals["a1"], vals["a2"])
            lcands = [lo[i], 1.0 - m12**2 / (m1 * a3**2)]
            ucands = [hi[i]]
            llab = [0, 3]
            ulab = [1]
        elif n == "a3":
            m12 = jnp.minimum(vals["a1"], vals["a2"])
            if "h" in free:
                stab = m12 / jnp.sqrt(m1 * (1.0 - vals["h_frac"]))
                com_lo = 0.0
            else:
                h = vals["h"]
                stab = 0.5 * (h + jnp.sqrt(h**2 + 4.0 * m12**2 / m1))
                com_lo = com_lo_fixed_h()
            lcands = [lo[i], r32[0] * vals["a2"], com_lo]
            ucands = [hi[i], _times(r32[1], vals["a2"]), stab]
            llab = [0, 2, 4]
            ulab = [1, 2, 3]
        else:  # delta, mass, k1, k2, k3
            lcands, ucands, llab, ulab = [lo[i]], [hi[i]], [0], [1]
        l, li = _pick(lcands, "max")
        u, ui = _pick(ucands, "min")
        L[n], U[n] = l, u
        Li[n] = jnp.asarray(llab)[li]
        Ui[n] = jnp.asarray(ulab)[ui]
        uu = jnp.maximum(u, l)  # an empty interval clamps to its lower end; _check flags it
        sig = jax.nn.sigmoid(zi[n])
        if n in ("a1", "a2", "a3", "mass"):
            x = jnp.exp(jnp.log(l) + (jnp.log(uu) - jnp.log(l)) * sig)
        else:
            x = l + (uu - l) * sig
        if n == "h":
            vals["h_frac"] = x  # a fraction of a3, converted to metres once a3 is known
        else:
            vals[n] = x
    if "h" in free:
        vals["h"] = vals["h_frac"] * vals["a3"]
    if density_mode:
        vals["mass"] = cons["density"] * (4.0 / 3.0) * jnp.pi * vals["a1"] * vals["a2"] * vals["a3"]
    x = jnp.stack([vals[n] for n in PARAMS])
    return x, L, U, Li, Ui


_BOUND_NAMES = ("box_lo", "box_hi", "ratio", "stability", "com_inside")


def body_from_params(x, inertia: str = "solid") -> Rattleback:
    r"""Build the `Rattleback` for a parameter vector in the order of `PARAMS`.

    **Arguments:**

    - `x`: shape (9,): `a1, a2, h, a3, delta, mass, k1, k2, k3` (m, m, m, m, rad, kg, -, -, -).
    - `inertia`: `"solid"` (homogeneous solid ellipsoid; `k` ignored) or `"free"`
        ($I_{11} = M(k_2a_2^2 + k_3a_3^2)$ and cyclically).

    **Returns:**

    A `Rattleback` (differentiable in `x`).
    """
    a = jnp.stack([x[0], x[1], x[3]])
    if inertia == "solid":
        return Rattleback.solid_ellipsoid(x[5], a, x[4], x[2])
    m = x[5] * x[6:9] * a**2
    moments = jnp.stack([m[1] + m[2], m[0] + m[2], m[0] + m[1]])
    return Rattleback(x[5], a, moments, x[4], x[2])


def params_from_body(body: Rattleback) -> np.ndarray:
    """Inverse of `body_from_params` (second-moment fractions from the principal moments)."""
    a = np.asarray(body.semi_axes, dtype=np.float64)
    J = np.asarray(body.principal_inertia, dtype=np.float64)
    M = float(body.mass)
    m = 0.5 * np.array([J[1] + J[2] - J[0], J[0] + J[2] - J[1], J[0] + J[1] - J[2]])
    k = m / (M * a**2)
    return np.array([a[0], a[1], float(body.com_offset), a[2], float(body.delta), M, *k])


# ----------------------------------------------------------------------------------------
# Feasibility check, independent of the decoder
# ----------------------------------------------------------------------------------------


def check_design(x, constraints: DesignConstraints, free: Sequence[str] = PARAMS, rtol: float = 1e-6):
    """Check every constraint on a parameter vector, independently of the reparametrisation.

    **Arguments:**

    - `x`: parameters in the order of `PARAMS` (see `body_from_params`).
    - `constraints`: a `DesignConstraints`.
    - `free`: names whose box bounds apply (fixed parameters are the user's choice, but
        the physical constraints -- stability, delta range, centre of mass inside -- always apply).
    - `rtol`: relative tolerance within which a bound counts as *active*.

    **Returns:**

    `(violated, active)`: two lists of human-readable strings.
    """
    x = np.asarray(x, dtype=np.float64)
    c = constraints
    a1, a2, h, a3, delta, M = x[:6]
    viol, act = [], []

    def bound(name, val, lo, hi, unit=""):
        span = max(abs(hi - lo), abs(val), 1e-300)
        if val < lo - rtol * abs(lo) or val > hi + rtol * abs(hi):
            viol.append(f"{name} = {val:.6g} {unit} outside [{lo:.6g}, {hi:.6g}] {unit}".replace("  ", " ").rstrip())
            return
        if abs(val - lo) <= rtol * span:
            act.append(f"{name} at its lower bound {lo:.6g} {unit}".rstrip())
        elif abs(val - hi) <= rtol * span:
            act.append(f"{name} at its upper bound {hi:.6g} {unit}".rstrip())

    for n, v in (("a1", a1), ("a2", a2), ("a3", a3)):
        if n in free:
            lo, hi = getattr(c, n)
            bound(n, v, lo, hi, "m")
    bound(
        "delta",
        delta,
        0.0 if "delta" not in free else c.delta[0],
        math.pi / 4 if "delta" not in free else c.delta[1],
        "rad",
    )
    if "h" in free:
        bound("h/a3", h / a3, *c.h_frac)
    elif not abs(h) < a3:
        viol.append(f"com_offset h = {h:.6g} m is not inside the body (|h| < a3 = {a3:.6g} m)")
    if "mass" in free and c.density is None:
        bound("mass", M, *c.mass, "kg")
    if c.inertia == "free":
        for j in range(3):
            if f"k{j + 1}" in free:
                bound(f"k{j + 1}", x[6 + j], *c.k)
    if c.a2_over_a1 is not None:
        bound("a2/a1", a2 / a1, *c.a2_over_a1)
    if c.a3_over_a2 is not None:
        bound("a3/a2", a3 / a2, *c.a3_over_a2)
    height = a3 - h
    for n, ai in (("a1", a1), ("a2", a2)):
        rho = ai**2 / a3
        need = (1 + c.stability_margin) * height
        if rho < need * (1 - rtol):
            viol.append(
                f"upright stability: radius of curvature {n}^2/a3 = {rho:.6g} m < (1+margin) x com height "
                f"(a3 - h) = {need:.6g} m"
            )
        elif rho <= need * (1 + rtol):
            act.append(f"stability bound ({n}^2/a3 = (1+margin)(a3 - h) = {need:.6g} m)")
    return viol, act


# ----------------------------------------------------------------------------------------
# Linear stage
# ----------------------------------------------------------------------------------------


def _readonly(a) -> np.ndarray:
    """A float64 copy of `a` that cannot be written to (results are immutable)."""
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


def _describe_peak(peak_hz: float | None) -> str:
    return "not simulated" if peak_hz is None else f"simulated peak {peak_hz:.6g} Hz"


def _describe_body(body: Rattleback) -> str:
    a = np.asarray(body.semi_axes) * 1e3
    return f"a = ({a[0]:.4g}, {a[1]:.4g}, {a[2]:.4g}) mm, delta = {float(body.delta):.4g} rad"


@dataclasses.dataclass(frozen=True, repr=False)
class LinearDesign:
    r"""Stage one of a design: the body whose *predicted* resonance is at the target.

    Found in a `DesignResult` as `stages["linear"]` (also `.linear`).

    **Fields:**

    - `body`: the designed `Rattleback` (best feasible start).
    - `target_hz`: the target (Hz).
    - `predicted_hz`: its `predicted_resonance_hz` (Hz).
    - `peak_hz`: its simulated spin peak (Hz), from the coarse design sweep (0.7 to 1.1
        of the target) with which stage two starts; `None` when stage two did not run.
    - `history`: loss $(\log f/f_T)^2$ per iteration of the chosen start (adam steps,
        then the Gauss-Newton polish), shape (steps + 20,).
    - `histories`: the same for every start, shape (n_starts, steps + 20).
    - `report`: dict with `target_hz`, `achieved_hz`, `relative_error`,
        `active_constraints`, `violated_constraints`, `n_starts`, `n_converged`, `spread`
        (min/max of every free parameter over the converged starts), `params`, `free`,
        `inertia`.
    - `starts_hz`: predicted resonance of every start at the end (Hz), shape (n_starts,).
    - `starts_params`: parameters of every start (order of `PARAMS`), shape (n_starts, 9).
    - `z`: the unconstrained vector of the best start (input of stage two).
    - `free`, `constraints`, `base`, `g`: the problem (`g` in m/s^2), for
        `refine_simulated_peak`.
    """

    body: Rattleback
    target_hz: float
    predicted_hz: float
    peak_hz: float | None
    history: np.ndarray
    histories: np.ndarray
    report: dict
    starts_hz: np.ndarray
    starts_params: np.ndarray
    z: np.ndarray
    free: tuple
    constraints: DesignConstraints
    base: np.ndarray
    g: float

    def __repr__(self) -> str:
        return (
            f"LinearDesign(target {self.target_hz:.6g} Hz: predicted resonance {self.predicted_hz:.6g} Hz, "
            f"{_describe_peak(self.peak_hz)}; {_describe_body(self.body)})"
        )


def _normalise_names(names, what):
    if names is None:
        return ()
    if isinstance(names, str):
        names = [s for s in names.replace(" ", "").split(",") if s]
    if isinstance(names, dict) and what == "fixed":
        names = list(names)
    if not isinstance(names, (list, tuple)) or not all(isinstance(n, str) for n in names):
        raise TypeError(
            f"{what} must be parameter names (a list of strings, or one comma-separated string) from "
            f"{', '.join(PARAMS)}, got {names!r}"
        )
    out = []
    for n in names:
        n = _ALIASES.get(n, n)
        if n not in PARAMS:
            raise ValueError(
                f"{what} names unknown parameter {n!r}; valid: {', '.join(PARAMS)} (com_offset = h, density -> mass)"
            )
        if n in out:
            raise ValueError(f"{what} lists {n!r} twice")
        out.append(n)
    return tuple(out)


def _prepare(target_hz, init, free, fixed, constraints):
    if isinstance(target_hz, (str, bytes, bool, np.bool_)) or target_hz is None:
        raise TypeError(f"target_hz must be a positive number in Hz, got {target_hz!r} ({type(target_hz).__name__})")
    if not (isinstance(target_hz, (int, float, np.floating, np.integer)) or np.ndim(target_hz) == 0):
        raise ValueError(f"target_hz must be a positive number in Hz, got {target_hz!r}")
    target = float(target_hz)
    if not (math.isfinite(target) and target > 0):
        raise ValueError(f"target_hz must be a positive finite frequency in Hz, got {target_hz!r}")
    cons = DesignConstraints() if constraints is None else constraints
    if isinstance(cons, dict):
        cons = DesignConstraints(**cons)
    cons.validate()
    free = _normalise_names(free, "free")
    if not free:
        raise ValueError("free must name at least one parameter, e.g. free=('a1', 'a2', 'delta')")
    if cons.inertia == "solid" and any(n.startswith("k") for n in free):
        raise ValueError("k1, k2, k3 can be free only with constraints.inertia='free'")
    if cons.density is not None and "mass" in free:
        raise ValueError("mass cannot be free when constraints.density is given (mass follows the geometry)")
    if init is None:
        init = PRESETS["paper-I"]
    if not isinstance(init, Rattleback):
        raise ValueError(f"init must be a Rattleback, got {type(init).__name__}")
    if np.ndim(init.mass) != 0:
        raise ValueError("init must be a single (unbatched) Rattleback")
    check_body(init, warn_unstable=False)
    base = params_from_body(init)
    if cons.inertia == "solid":
        base[6:9] = 0.2
    if fixed is not None:
        if isinstance(fixed, dict):
            items = {_normalise_names([k], "fixed")[0]: float(v) for k, v in fixed.items()}  # pyright: ignore[reportGeneralTypeIssues]
        else:
            items = {n: None for n in _normalise_names(fixed, "fixed")}
        both = set(items) & set(free)
        if both:
            raise ValueError(f"parameters {sorted(both)} are listed both as free and as fixed")
        for n, v in items.items():
            if v is not None:
                base[_IDX[n]] = v
    if cons.density is not None:
        base[5] = cons.density * 4.0 / 3.0 * math.pi * base[0] * base[1] * base[3]
    # Fixed values must themselves be admissible.
    for n in ("a1", "a2", "a3"):
        if not base[_IDX[n]] > 0:
            raise ValueError(f"fixed {n} must be > 0 m, got {base[_IDX[n]]!r}")
    if "delta" not in free and not (0 < base[4] < math.pi / 4):
        raise ValueError(f"fixed delta must lie in (0, pi/4) rad, got {base[4]!r}")
    if not base[5] > 0:
        raise ValueError(f"mass must be > 0 kg, got {base[5]!r}")
    return target, cons, free, base


def resonance_closed_form(body: Rattleback, coupled_is_slow, g: float = G):
    r"""$2 f$ of one labelled mode from the closed-form rest eigenvalues (Hz).

    `rest_eigenvalues` orders the modes fast first; `coupled_is_slow` (bool) picks the
    slow one. With the label that `mode_frequencies` assigns, this *equals*
    `predicted_resonance_hz` and has the same gradient (the label is piecewise
    constant), but inside the vmapped optimiser it compiles faster: the label needs an
    autodiff Jacobian of the vector field, the frequency does not (compile of a whole
    design 13 CPU s against 17 to 19 s optimising `predicted_resonance_hz` directly,
    `benchmarks/design_compile.py`). The optimiser uses it with the label of each start,
    and every result is re-evaluated with `predicted_resonance_hz` itself.
    """
    lam = rest_eigenvalues(body, g)
    f_fast = jnp.abs(jnp.imag(lam[1])) / (2 * jnp.pi)
    f_slow = jnp.abs(jnp.imag(lam[3])) / (2 * jnp.pi)
    return 2.0 * jnp.where(coupled_is_slow, f_slow, f_fast)


_N_POLISH = 20


def _linear_residual(z, base, cons, label, log_target, g, free, inertia, density_mode):
    x, *_ = _decode(z, base, free, cons, density_mode)
    return jnp.log(resonance_closed_form(body_from_params(x, inertia), label, g)) - log_target


def _one_start(z0, base, cons, label, log_target, lr, *, g, free, inertia, density_mode, steps, n_polish):
    """Adam from `z0`, then a Gauss-Newton polish; one start of the linear stage."""

    def rfun(z, base, cons, label, log_target):
        return _linear_residual(z, base, cons, label, log_target, g, free, inertia, density_mode)

    sched = optax.exponential_decay(lr, transition_steps=steps, decay_rate=1e-2)
    opt = optax.adam(sched)
    state = opt.init(z0)
    vg = jax.value_and_grad(lambda z: rfun(z, base, cons, label, log_target) ** 2)

    def step(carry, _):
        z, st = carry
        l, gz = vg(z)
        gz = jnp.where(jnp.isfinite(gz), gz, 0.0)
        upd, st = opt.update(gz, st, z)
        return (optax.apply_updates(z, upd), st), l

    (z, _), hist = jax.lax.scan(step, (z0, state), None, length=steps)

    # Gauss-Newton polish on the scalar residual r = log f - log f_T (min-norm step,
    # clipped): quadratic convergence to the 1e-4 tolerance once adam is close.
    vgr = jax.value_and_grad(lambda z: rfun(z, base, cons, label, log_target))

    def polish(z, _):
        r, gr = vgr(z)
        dz = -r * gr / (gr @ gr + 1e-30)
        n = jnp.sqrt(dz @ dz)
        dz = jnp.where(n > 0.5, dz * 0.5 / n, dz)
        dz = jnp.where(jnp.all(jnp.isfinite(dz)), dz, 0.0)
        return z + dz, r**2

    z, hist2 = jax.lax.scan(polish, z, None, length=n_polish)
    x, L, U, Li, Ui = _decode(z, base, free, cons, density_mode)
    # sigma(z) per parameter, signed by the direction that lowers the loss (+1: up)
    r, gr = vgr(z)
    sig = jnp.stack([jax.nn.sigmoid(z), -jnp.sign(r * gr)])
    return z, x, jnp.concatenate([hist, hist2]), sig, jnp.stack([Li[n] for n in free]), jnp.stack([Ui[n] for n in free])


@functools.partial(jax.jit, static_argnames=("g", "free", "inertia", "density_mode", "steps", "n_polish"))
def _linear_run(z0, base, cons, labels, log_target, lrs, *, g, free, inertia, density_mode, steps, n_polish):
    """Every start of the linear stage at once (vmapped); one compile per static configuration."""
    one = functools.partial(
        _one_start, g=g, free=free, inertia=inertia, density_mode=density_mode, steps=steps, n_polish=n_polish
    )
    return jax.vmap(one, in_axes=(0, None, None, 0, None, 0))(z0, base, cons, labels, log_target, lrs)


@functools.partial(jax.jit, static_argnames=("inertia",))
def _true_resonance_batch(xs, g, inertia):
    """`predicted_resonance_hz` and the coupled-mode label for a batch of parameter vectors."""
    bodies = jax.vmap(lambda x: body_from_params(x, inertia))(xs)
    fc, fu = jax.vmap(mode_frequencies, in_axes=(0, None))(bodies, g)
    return 2.0 * fc, fc < fu  # predicted_resonance_hz is 2 f_coupled


@functools.partial(jax.jit, static_argnames=("free", "density_mode"))
def _decode_batch(z, base, free, cons, density_mode):
    return jax.vmap(lambda zz: _decode(zz, base, free, cons, density_mode)[0])(z)


_decode_jit = jax.jit(_decode, static_argnames=("free", "density_mode"))


def _z_from_x(x, base, free, cons_arrays, density_mode):
    """Unconstrained z reproducing `x` as closely as the sequential intervals allow."""
    z = np.zeros(len(free))
    # decode sequentially: each interval depends only on earlier entries
    for k, n in enumerate(free):
        _, L, U, _, _ = _decode_jit(jnp.asarray(z), jnp.asarray(x), free, cons_arrays, density_mode)
        l, u = float(L[n]), float(max(U[n], L[n]))
        v = float(x[_IDX[n]] / x[_IDX["a3"]]) if n == "h" else float(x[_IDX[n]])
        if n in ("a1", "a2", "a3", "mass"):
            l, u, v = math.log(l), math.log(u), math.log(max(v, 1e-300))
        t = (v - l) / (u - l) if u > l else 0.5
        t = min(max(t, 1e-3), 1 - 1e-3)
        z[k] = math.log(t / (1 - t))
    return z


def design_for_resonance(
    target_hz: float,
    init: Rattleback | None = None,
    free: Sequence[str] | str = ("a1", "a2", "delta"),
    fixed: Sequence[str] | dict | None = None,
    constraints: DesignConstraints | dict | None = None,
    *,
    n_starts: int = 16,
    steps: int = 300,
    learning_rate: float = 0.1,
    tol: float = 1e-4,
    seed: int = 0,
    g: float = G,
    stage: str = "linear",
    nonlinear_options: dict | None = None,
) -> DesignResult:
    r"""Choose the free parameters so that the predicted spin resonance is at `target_hz`.

    Minimises $(\log f(\theta) - \log f_T)^2$, $f$ = `predicted_resonance_hz` ($2 f_{coupled}$,
    Hz), with `optax.adam` (exponentially decaying rate) followed by a few clipped
    Gauss-Newton steps, from `n_starts` initial guesses at once (`jax.vmap`): the
    first is `init` itself, the others random in the unconstrained space. Constraints
    hold for every iterate by reparametrisation (module docstring, `DesignConstraints`).

    **Arguments:**

    - `target_hz`: target base-excitation frequency in Hz.
    - `init`: the starting `Rattleback`; also supplies the fixed parameters (default
        the `paper-I` preset).
    - `free`: parameter names among `a1, a2, a3, delta, h` (or `com_offset`), `mass`,
        and `k1, k2, k3` for `inertia="free"`; a comma-separated string is accepted.
    - `fixed`: names (redundant with `free`, checked for overlap) or a dict
        `{name: value}` overriding `init`'s value (SI units). Everything not free is fixed.
    - `constraints`: a `DesignConstraints` (or a dict of its fields).
    - `n_starts`, `steps`, `learning_rate`, `seed`: multi-start optimiser settings.
    - `tol`: required relative error $|f - f_T|/f_T$.
    - `g`: gravitational acceleration in m/s^2.
    - `stage`: `"linear"` or `"nonlinear"` (then `refine_simulated_peak` runs too, with
        `nonlinear_options` as keyword arguments).

    **Returns:**

    A `DesignResult` whose `.body` is the design of the stage asked for;
    `.stages["linear"]` (a `LinearDesign`) and, for `stage="nonlinear"`,
    `.stages["nonlinear"]` (a `PeakDesign`) hold each stage's body and numbers.

    **Raises:**

    `ValueError` for invalid input (before compiling), and when no start reaches `tol`:
    the message gives the closest predicted resonance and names the bounds that bind.
    """
    target, cons, free, base = _prepare(target_hz, init, free, fixed, constraints)
    if not (isinstance(n_starts, int) and n_starts >= 1):
        raise ValueError(f"n_starts must be an int >= 1, got {n_starts!r}")
    if not (isinstance(steps, int) and steps >= 1):
        raise ValueError(f"steps must be an int >= 1, got {steps!r}")
    if stage not in ("linear", "nonlinear"):
        raise ValueError(f"stage must be 'linear' or 'nonlinear', got {stage!r}")
    density_mode = cons.density is not None
    ca = cons.arrays()
    # A fixed-only violation cannot be repaired by the optimiser when it involves no free parameter.
    fixed_viol = check_design(base, cons, free=())[0]
    rng = np.random.default_rng(seed)
    z0 = rng.normal(0.0, 1.5, size=(n_starts, len(free)))
    z0[0] = _z_from_x(base, base, free, ca, density_mode)
    z, xs, fs, hists, sig, Li, Ui = _run_linear(z0, base, ca, target, learning_rate, free, cons, float(g), steps)
    rel = np.abs(fs - target) / target
    checks = [check_design(x, cons, free=free) for x in xs]
    feasible = np.array([not v for v, _ in checks]) & np.isfinite(fs)
    ok = feasible & (rel < tol)
    if not ok.any():
        _raise_infeasible(target, free, cons, xs, fs, rel, feasible, sig, Li, Ui, fixed_viol, tol)
    # All converged starts meet the tolerance; pick the one nearest to `init` (in the
    # unconstrained space), so that a design is a small change of the body one starts from.
    cand = np.where(ok)[0]
    dist = np.linalg.norm(z[cand] - z0[0], axis=-1)
    best = int(cand[np.argmin(dist)])
    body = body_from_params(jnp.asarray(xs[best]), cons.inertia)
    viol, act = checks[best]
    act = act + _active_from_sigmoid(free, sig[best], Li[best], Ui[best])
    spread = {n: (float(xs[ok, _IDX[n]].min()), float(xs[ok, _IDX[n]].max())) for n in free}
    report = dict(
        target_hz=target,
        achieved_hz=float(fs[best]),
        relative_error=float(rel[best]),
        active_constraints=sorted(set(act)),
        violated_constraints=viol,
        n_starts=n_starts,
        n_converged=int(ok.sum()),
        spread=spread,
        params={n: float(xs[best, _IDX[n]]) for n in PARAMS if cons.inertia == "free" or not n.startswith("k")},
        free=list(free),
        inertia=cons.inertia,
    )
    linear = LinearDesign(
        body=body,
        target_hz=target,
        predicted_hz=float(fs[best]),
        peak_hz=None,
        history=_readonly(hists[best]),
        histories=_readonly(hists),
        report=report,
        starts_hz=_readonly(fs),
        starts_params=_readonly(xs),
        z=_readonly(z[best]),
        free=free,
        constraints=cons,
        base=_readonly(xs[best]),
        g=float(g),
    )
    res = DesignResult(linear=linear)
    if stage == "nonlinear":
        return refine_simulated_peak(res, **(nonlinear_options or {}))
    return res


def _run_linear(z0, base, ca, target, lr, free, cons, g: float, steps: int):
    """Label the coupled mode of every start, optimise, and re-evaluate with `predicted_resonance_hz`."""
    density_mode = cons.density is not None
    jbase = jnp.asarray(base)
    gj = jnp.asarray(g, jnp.float64)
    x0 = _decode_batch(jnp.asarray(z0), jbase, free, ca, density_mode)
    _, labels = _true_resonance_batch(x0, gj, cons.inertia)
    run = functools.partial(
        _linear_run, g=g, free=free, inertia=cons.inertia, density_mode=density_mode, steps=steps, n_polish=_N_POLISH
    )
    # Start 0 (the initial body) takes only Gauss-Newton steps, a minimum-norm path from
    # `init`; the random starts run adam first.
    lrs = jnp.full((z0.shape[0],), lr, dtype=jnp.float64).at[0].set(0.0)
    z, xs, hists, sig, Li, Ui = run(jnp.asarray(z0), jbase, ca, labels, jnp.asarray(math.log(target)), lrs)
    fs, labels_end = _true_resonance_batch(xs, gj, cons.inertia)
    # A start whose coupled-mode label changed on the way is re-labelled once and rerun.
    if bool(jnp.any(labels_end != labels)):
        z, xs, hists, sig, Li, Ui = run(z, jbase, ca, labels_end, jnp.asarray(math.log(target)), lrs * 0.1)
        fs, _ = _true_resonance_batch(xs, gj, cons.inertia)
    return tuple(np.asarray(a) for a in (z, xs, fs, hists, sig, Li, Ui))


def _active_from_sigmoid(free, sig, Li, Ui, eps=1e-4, pushing=False):
    """Bounds a parameter sits at (within `eps` of its interval in sigma), with labels.

    With `pushing`, also a parameter in the outer 10% of its interval whose loss
    gradient points at that end (the bound the optimiser is pressing against)."""
    out = []
    for k, n in enumerate(free):
        s, d = sig[0][k], sig[1][k]
        lo_hit = s < eps or (pushing and s < 0.1 and d < 0)
        hi_hit = s > 1 - eps or (pushing and s > 0.9 and d > 0)
        if lo_hit:
            out.append(f"{n} at its {_LABELS[_BOUND_NAMES[int(Li[k])]]}")
        elif hi_hit:
            out.append(f"{n} at its {_LABELS[_BOUND_NAMES[int(Ui[k])]]}")
    return out


def _raise_infeasible(target, free, cons, xs, fs, rel, feasible, sig, Li, Ui, fixed_viol, tol):
    if fixed_viol and not feasible.any():
        raise ValueError(
            "the fixed parameters violate a constraint no free parameter can repair: " + "; ".join(fixed_viol)
        )
    fin = np.where(np.isfinite(fs), rel, np.inf)
    best = int(np.argmin(fin))
    f = fs[best]
    side = "above" if target > f else "below"
    binding = _active_from_sigmoid(free, sig[best], Li[best], Ui[best], eps=1e-3, pushing=True)
    if not binding:
        binding = ["no bound is at its limit (the optimiser did not converge: try more steps or starts)"]
    vals = ", ".join(f"{n} = {xs[best, _IDX[n]]:.4g} {_UNITS[n]}".rstrip() for n in free)
    raise ValueError(
        f"target_hz = {target:.6g} Hz is not reachable with free = {', '.join(free)} under these constraints: "
        f"the closest design ({vals}) predicts {f:.6g} Hz (relative error {rel[best]:.3g} > tol {tol:g}); "
        f"the target lies {side} every reachable predicted resonance. Binding: "
        + "; ".join(binding)
        + ". Relax that bound or free another parameter."
    )


# ----------------------------------------------------------------------------------------
# Simulated sweeps
# ----------------------------------------------------------------------------------------


def _lane_spin(body, freq_hz, accel, drag, t1, n_avg, rtol, adjoint):
    """Mean spin rate (rad/s) over the last quarter of [0, t1] for one forcing frequency."""
    model = Model(body, base=Sinusoid(accel, freq_hz), drag=drag)
    y0 = upright_state()
    ts = jnp.linspace(0.75 * t1, t1, n_avg)
    out = integrate(
        y0,
        t1=t1,
        args=model,
        stepping=Adaptive(rtol, rtol * 1e-2, 0.1 / freq_hz, diffrax.Tsit5()),
        ts=ts,
        save_fn=_spin,
        max_steps=50_000,
        adjoint=adjoint,
    )
    return jnp.mean(out.ys), out.status == SUCCESSFUL


def _spin(t, y, model):
    return spin_rate(y)


def peak_estimate(spins, freqs_hz, temperature: float = 0.03):
    r"""Smooth peak location of a spin-vs-frequency curve: a softmax-weighted mean frequency.

    $\hat f = \sum_i w_i f_i$ with $w = \mathrm{softmax}(s_i / (\tau \max_j s_j))$, the
    maximum held constant under differentiation; as $\tau\to 0$ this is the arg-max.

    **Arguments:**

    - `spins`: spin rates (rad/s) on the grid, shape (n,).
    - `freqs_hz`: grid (Hz), shape (n,).
    - `temperature`: $\tau$, relative to the peak spin.

    **Returns:**

    `(f_hat, s_hat)`: the peak frequency estimate (Hz) and the softmax-weighted spin (rad/s).
    """
    smax = jax.lax.stop_gradient(jnp.max(spins))
    w = jax.nn.softmax(spins / (temperature * smax))
    return w @ freqs_hz, w @ spins


def width_estimate(spins, freqs_hz, temperature: float = 0.03, threshold_temperature: float = 0.1, level: float = 0.5):
    r"""Smooth width (Hz) of a spin-vs-frequency resonance: a soft count of lanes above `level` x maximum.

    $\hat w = \Delta f \sum_i \sigma\big((|s_i|/\hat s - \ell)/\tau_w\big)$, with
    $\hat s$ the softmax-weighted peak spin of `peak_estimate` (differentiable) and
    $\Delta f$ the grid step. As $\tau_w \to 0$ this is the number of grid points at or
    above $\ell$ times the maximum times the step: for $\ell = 1/2$ the full width at
    half maximum on that grid.
    The estimate saturates at the window width when the half-maximum region reaches the
    grid edges; `refine_simulated_peak` reports that.

    **Arguments:**

    - `spins`: spin rates (rad/s) on an equally spaced grid, shape (n,).
    - `freqs_hz`: the grid (Hz), shape (n,).
    - `temperature`: softmax temperature of the peak spin (as `peak_estimate`).
    - `threshold_temperature`: $\tau_w$, width of the soft threshold relative to the peak.
    - `level`: $\ell \in (0, 1)$, the fraction of the peak spin that defines the width
        (0.5: full width at half maximum).

    **Returns:**

    The width estimate in Hz.
    """
    s = jnp.abs(spins)
    _, s_hat = peak_estimate(s, freqs_hz, temperature)
    df = (freqs_hz[-1] - freqs_hz[0]) / (freqs_hz.shape[0] - 1)
    return df * jnp.sum(jax.nn.sigmoid((s / s_hat - level) / threshold_temperature))


def resonance_width(freqs_hz, spins, level: float = 0.5):
    """Full width (Hz) of a sampled resonance at `level` x its maximum, by linear interpolation.

    The region is the contiguous run of grid points around the largest `|spin|` with
    `|spin| >= level * max`; its ends are interpolated linearly to the crossings.
    NaN where the run reaches either end of the grid (the width is not resolved) or no
    lane succeeded. A plain NumPy computation, independent of `width_estimate`.

    **Arguments:**

    - `freqs_hz`: increasing grid (Hz), shape (n,).
    - `spins`: spin rates (rad/s), NaN in failed lanes, shape (n,).
    - `level`: fraction of the peak in (0, 1) (0.5: full width at half maximum).

    **Returns:**

    The width in Hz (float).

    **Raises:**

    `ValueError` for `level` outside (0, 1).
    """
    if not (0 < level < 1):
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    f = np.asarray(freqs_hz, dtype=np.float64)
    s = np.abs(np.asarray(spins, dtype=np.float64))
    if not np.any(np.isfinite(s)):
        return float("nan")
    k = int(np.nanargmax(s))
    half = level * s[k]
    lo = k
    while lo > 0 and np.isfinite(s[lo - 1]) and s[lo - 1] >= half:
        lo -= 1
    hi = k
    while hi < f.size - 1 and np.isfinite(s[hi + 1]) and s[hi + 1] >= half:
        hi += 1
    if lo == 0 or hi == f.size - 1 or not (np.isfinite(s[lo - 1]) and np.isfinite(s[hi + 1])):
        return float("nan")
    fl = f[lo - 1] + (half - s[lo - 1]) / (s[lo] - s[lo - 1]) * (f[lo] - f[lo - 1])
    fh = f[hi] + (s[hi] - half) / (s[hi] - s[hi + 1]) * (f[hi + 1] - f[hi])
    return float(fh - fl)


@dataclasses.dataclass(frozen=True, repr=False)
class PeakDesign:
    """Stage two of a design: the body whose *simulated* spin peak is at the target.

    Found in a `DesignResult` as `stages["nonlinear"]` (also `.nonlinear`).

    **Fields:**

    - `body`: the design whose simulated spin peak is at the target.
    - `target_hz`: target (Hz).
    - `predicted_hz`: its linear `predicted_resonance_hz` (Hz).
    - `peak_hz`: smooth peak estimate of the design sweep at the end (Hz).
    - `history`: a tuple of dicts, one per evaluated iterate: `peak_hz`, `loss`,
        `grad_norm`, `peak_spin` (softmax-weighted, rad/s), `width_hz`, `accepted` (a
        rejected climb step is recorded with `False`).
    - `initial_peak_hz`: the simulated peak of the linear design (coarse wide sweep, Hz).
    - `report`: settings (`objective`, `accel_amplitude`, `horizon_s`, `grid_hz`,
        `retarget_hz`, `drag`), `width_hz`, `width_saturated`, `params` and the final
        constraint check (`violated_constraints`, `active_constraints`).
    """

    body: Rattleback
    target_hz: float
    predicted_hz: float
    peak_hz: float
    history: tuple
    initial_peak_hz: float
    report: dict

    def __repr__(self) -> str:
        return (
            f"PeakDesign(target {self.target_hz:.6g} Hz: predicted resonance {self.predicted_hz:.6g} Hz, "
            f"{_describe_peak(self.peak_hz)}, objective {self.report['objective']!r}; "
            f"{_describe_body(self.body)})"
        )


@dataclasses.dataclass(frozen=True, repr=False)
class DesignResult:
    r"""Result of `design_for_resonance` and `refine_simulated_peak`: every stage of one design.

    `.body` is the design of the last stage that ran (the stage asked for);
    `.stages` maps each stage's name to its result. `print(res)` (or `res.summary()`)
    says which stage `.body` is, with each stage's predicted resonance and simulated peak.

    **Fields:**

    - `linear`: the `LinearDesign` of stage one (also `stages["linear"]`).
    - `nonlinear`: the `PeakDesign` of stage two (also `stages["nonlinear"]`), or `None`
        when only stage one ran.

    **Properties** (those of the final stage):

    - `stage`: `"linear"` or `"nonlinear"`, the stage `.body` comes from.
    - `stages`: read-only mapping from stage name to its result, in the order they ran.
    - `body`: the designed `Rattleback`.
    - `predicted_hz`: its `predicted_resonance_hz` ($2 f_{coupled}$, Hz).
    - `peak_hz`: its simulated spin peak in the design sweep (Hz); `None` for a
        stage-one result (no simulation ran).
    - `report`, `history`: the final stage's (see `LinearDesign` and `PeakDesign`).
    - `target_hz`, `free`, `constraints`, `g`: the problem (Hz, names, bounds, m/s^2).
    """

    linear: LinearDesign
    nonlinear: PeakDesign | None = None

    @property
    def stage(self) -> str:
        return "linear" if self.nonlinear is None else "nonlinear"

    @property
    def stages(self) -> Mapping[str, LinearDesign | PeakDesign]:
        out = {"linear": self.linear}
        if self.nonlinear is not None:
            out["nonlinear"] = self.nonlinear
        return types.MappingProxyType(out)

    @property
    def _final(self) -> LinearDesign | PeakDesign:
        return self.linear if self.nonlinear is None else self.nonlinear

    @property
    def body(self) -> Rattleback:
        return self._final.body

    @property
    def predicted_hz(self) -> float:
        return self._final.predicted_hz

    @property
    def peak_hz(self) -> float | None:
        return self._final.peak_hz

    @property
    def report(self) -> dict:
        return self._final.report

    @property
    def history(self):
        return self._final.history

    @property
    def target_hz(self) -> float:
        return self.linear.target_hz

    @property
    def free(self) -> tuple:
        return self.linear.free

    @property
    def constraints(self) -> DesignConstraints:
        return self.linear.constraints

    @property
    def g(self) -> float:
        return self.linear.g

    def summary(self) -> str:
        """Which stage `.body` is, and every stage's predicted resonance and simulated peak (Hz)."""
        lines = [
            f"DesignResult: target {self.target_hz:.6g} Hz, free {', '.join(self.free)}; "
            f".body is stages[{self.stage!r}]: predicted resonance {self.predicted_hz:.6g} Hz, "
            f"{_describe_peak(self.peak_hz)}"
        ]
        for name, d in self.stages.items():
            mark = "*" if name == self.stage else " "
            lines.append(
                f"{mark} {name:9s}  predicted resonance {d.predicted_hz:.6g} Hz, {_describe_peak(d.peak_hz)}; "
                f"{_describe_body(d.body)}"
            )
        return "\n".join(lines)

    def __repr__(self) -> str:
        return self.summary()


def refine_simulated_peak(
    linear: DesignResult | LinearDesign,
    *,
    accel_amplitude: float = 3.0,
    drag=None,
    window: float = 0.06,
    n_lanes: int = 13,
    horizon_cycles: float = 60.0,
    temperature: float = 0.03,
    steps: int = 8,
    max_step_norm: float = 0.3,
    rtol: float = 1e-6,
    objective: str = "peak",
    spin_weight: float = 0.05,
    width_level: float = 0.5,
) -> DesignResult:
    r"""Stage two: place the *simulated* spin-resonance peak at the target.

    1. A coarse wide sweep (0.7 to 1.1 of the target) of the linear design locates its
       simulated peak $f_0$; the linear stage is rerun for the target $f_T^2/f_0$ (a
       secant step: the peak-to-prediction ratio is nearly invariant).
    2. Refinement: the smooth `peak_estimate` of an `n_lanes` sweep over
       $f_T(1 \pm$ `window`$)$, each lane a Tsit5 solve over `horizon_cycles` forcing
       periods, is differentiated with `jax.jacfwd` through `diffrax.ForwardMode()`
       with respect to the unconstrained design vector. The update is the minimum-norm
       Gauss-Newton step of the residual $(\hat f - f_T)/f_T$, passed through
       `optax.chain(optax.clip_by_global_norm(max_step_norm), optax.sgd(1.0))`.
       With `objective="spin"` (two or more free parameters) the step also climbs the
       log peak spin in the null space of the frequency gradient (weight `spin_weight`),
       keeping the frequency fixed to first order; a step that loses more than 10 % of
       the spin or moves the peak away is rejected and the weight halved; two
       frequency-only steps end the climb. `objective="bandwidth"` climbs the log of
       the resonance width (`width_estimate`, soft full width at half maximum of the
       same sweep) in the same way; use a `window` wide enough to hold the half-maximum
       region (`report["width_saturated"]` says when the end lanes are above half
       maximum).

    **Arguments:**

    - `linear`: a `DesignResult` of `design_for_resonance` (its stage one is refined; a
        result that already has a stage two is refined again from stage one), or its
        `LinearDesign`.
    - `accel_amplitude`: platform acceleration amplitude in m/s^2 (paper: 3).
    - `drag`: an `AbstractDissipation` or `None` (conservative, as the paper's sweeps).
    - `window`, `n_lanes`: the refinement grid, relative half-width and number of lanes.
    - `horizon_cycles`: simulated time in forcing periods of the target.
    - `temperature`: softmax temperature of `peak_estimate`.
    - `steps`: refinement iterations; `max_step_norm`: global-norm clip in z-space.
    - `rtol`: solver tolerance of the design sweep.
    - `objective`: `"peak"`, `"spin"` (maximise the resonant spin) or `"bandwidth"`
        (maximise the resonance width), both with the peak kept at the target.
    - `spin_weight`: step length (in z-space) of the spin or bandwidth climb.
    - `width_level`: the bandwidth is the width at this fraction of the peak spin
        (0.5: full width at half maximum; a higher level suits a window that cannot hold
        the half-maximum region).

    **Returns:**

    A `DesignResult` with both stages: `.body` is the stage-two design,
    `.stages["nonlinear"]` its `PeakDesign`, `.stages["linear"]` the stage-one design with
    its simulated peak from the coarse sweep.

    **Raises:**

    `TypeError` when `linear` is not a design result; `ValueError` for invalid settings,
    or when no simulated peak is found in the coarse sweep (the body does not spin up at
    this amplitude).
    """
    if isinstance(linear, DesignResult):
        linear = linear.linear
    if not isinstance(linear, LinearDesign):
        raise TypeError(f"linear must be a DesignResult (or its LinearDesign), got {type(linear).__name__}")
    if not (0 < accel_amplitude < linear.g):
        raise ValueError(f"accel_amplitude must be in (0, g={linear.g}) m/s^2, got {accel_amplitude!r}")
    if not (0 < window < 0.5):
        raise ValueError(f"window must be in (0, 0.5), got {window!r}")
    if not (isinstance(n_lanes, int) and n_lanes >= 3):
        raise ValueError(f"n_lanes must be an int >= 3, got {n_lanes!r}")
    if objective not in ("peak", "spin", "bandwidth"):
        raise ValueError(f"objective must be 'peak', 'spin' or 'bandwidth', got {objective!r}")
    if not (math.isfinite(spin_weight) and spin_weight > 0):
        raise ValueError(f"spin_weight must be > 0, got {spin_weight!r}")
    if not (0 < width_level < 1):
        raise ValueError(f"width_level must be in (0, 1), got {width_level!r}")
    target = linear.target_hz
    cons = linear.constraints
    free = linear.free
    density_mode = cons.density is not None
    ca = cons.arrays()
    t1 = horizon_cycles / target
    base = jnp.asarray(linear.base)
    # The conservative model as a zero QuadraticDrag (exactly the same vector field): one
    # compiled design sweep serves both the conservative case and the paper's drag.
    sim_drag = QuadraticDrag(0.0, 0.0) if drag is None else drag

    # -- 1. coarse sweep of the linear design and secant retarget
    coarse = np.linspace(0.7, 1.1, 33) * target
    s0, okc = _design_sweep(linear.body, coarse, accel_amplitude, sim_drag, t1, rtol)
    if not np.all(okc):
        raise ValueError(f"design sweep failed in {int((~okc).sum())} lanes (solver); try a looser rtol")
    f0 = float(coarse[np.argmax(s0)])
    k0 = int(np.argmax(s0))
    if k0 in (0, coarse.size - 1) or s0[k0] < 1.2 * min(s0[0], s0[-1]):
        raise ValueError(
            f"no spin resonance found between {coarse[0]:.4g} and {coarse[-1]:.4g} Hz for the linear design "
            f"(max spin {s0.max():.3g} rad/s at {coarse[k0]:.4g} Hz, not an interior peak); raise accel_amplitude "
            "or horizon_cycles"
        )
    z = _retarget(linear, target**2 / f0)

    # -- 2. forward-mode refinement
    grid = jnp.linspace(1 - window, 1 + window, n_lanes) * target
    est = _peak_fn(free, cons.inertia, density_mode, objective)
    opt = optax.chain(optax.clip_by_global_norm(max_step_norm), optax.sgd(1.0))
    state = opt.init(z)
    history = []
    args = (
        base,
        ca,
        grid,
        jnp.asarray(accel_amplitude),
        sim_drag,
        jnp.asarray(t1),
        jnp.asarray(temperature),
        jnp.asarray(rtol),
        jnp.asarray(width_level),
    )

    def evaluate(zz):
        val, jac, ok, spins = est(zz, *args)
        if not bool(np.all(np.asarray(ok))):
            raise ValueError("design sweep failed in some lanes during refinement; try a looser rtol")
        return np.asarray(val), np.asarray(jac), np.asarray(spins)

    def record(val, jac, accepted=True):
        r = (val[0] - target) / target
        history.append(
            dict(
                peak_hz=float(val[0]),
                loss=float(r**2),
                grad_norm=float(np.linalg.norm(jac[0] / target)),
                peak_spin=float(np.exp(val[1])),
                width_hz=float(np.exp(val[2])),
                accepted=accepted,
            )
        )

    climb = objective in ("spin", "bandwidth") and len(free) > 1
    kc = 1 if objective == "spin" else 2  # row of the climbed quantity (log spin, log width)
    w = spin_weight
    val, jac, spins = evaluate(z)
    record(val, jac)
    n_polish = 2 if climb else 0  # frequency-only steps after the spin climb
    for it in range(steps + n_polish):
        r = (val[0] - target) / target
        gr = jac[0] / target
        d = r * gr / (gr @ gr + 1e-30)
        if climb and it < steps:
            gs = jac[kc]
            gs_perp = gs - (gs @ gr) / (gr @ gr + 1e-30) * gr
            d = d - w * gs_perp / (np.linalg.norm(gs_perp) + 1e-30)
        upd, state_try = opt.update(jnp.asarray(d), state, z)
        z_try = optax.apply_updates(z, upd)
        val_try, jac_try, spins_try = evaluate(z_try)
        r_try = (val_try[0] - target) / target
        if climb and it < steps and (val_try[kc] < val[kc] + math.log(0.9) or abs(r_try) > max(2 * abs(r), 5e-3)):
            # The climb left the resonance (spin/width fell or the peak moved away): reject, halve the weight.
            record(val_try, jac_try, accepted=False)
            w *= 0.5
            continue
        z, state, val, jac, spins = z_try, state_try, val_try, jac_try, spins_try
        record(val, jac)
    history_acc = [h for h in history if h["accepted"]]
    width_saturated = bool(np.any(np.abs(spins[[0, -1]]) >= width_level * np.max(np.abs(spins))))
    x, *_ = _decode_jit(z, base, free, ca, density_mode)
    body = body_from_params(x, cons.inertia)
    viol, act = check_design(np.asarray(x), cons, free=free)
    nonlinear = PeakDesign(
        body=body,
        target_hz=target,
        predicted_hz=float(predicted_resonance_hz(body, linear.g)),
        peak_hz=history_acc[-1]["peak_hz"],
        history=tuple(history),
        initial_peak_hz=f0,
        report=dict(
            accel_amplitude=accel_amplitude,
            horizon_s=t1,
            grid_hz=np.asarray(grid).tolist(),
            retarget_hz=target**2 / f0,
            violated_constraints=viol,
            active_constraints=act,
            objective=objective,
            drag=None if drag is None else repr(drag),
            width_hz=history_acc[-1]["width_hz"],
            width_saturated=width_saturated,
            params={n: float(x[_IDX[n]]) for n in PARAMS if cons.inertia == "free" or not n.startswith("k")},
        ),
    )
    return DesignResult(linear=dataclasses.replace(linear, peak_hz=f0), nonlinear=nonlinear)


def _retarget(linear: LinearDesign, new_target_hz: float):
    """Move the linear design, from its own z, onto predicted resonance `new_target_hz`.

    Reuses the compiled linear runner (same shapes: every start is the current z, with a
    tiny adam rate), so the Gauss-Newton polish makes a minimum-norm move: the design
    changes as little as possible.
    """
    cons = linear.constraints
    steps = linear.histories.shape[1] - _N_POLISH
    n = linear.histories.shape[0]
    z0 = np.tile(linear.z, (n, 1))
    z, xs, fs, *_ = _run_linear(z0, linear.base, cons.arrays(), new_target_hz, 1e-4, linear.free, cons, linear.g, steps)
    if not abs(float(fs[0]) - new_target_hz) <= 1e-6 * new_target_hz:
        raise ValueError(
            f"cannot move the design's predicted resonance to {new_target_hz:.6g} Hz (reached {float(fs[0]):.6g} Hz): "
            "a bound binds; see design_for_resonance's message for this target"
        )
    return z[0]


def _peak_fn(free, inertia, density_mode, objective):
    """The compiled stage-two evaluation `fn(z, *args) -> (val, jac, ok, spins)` for one static configuration.

    Every objective shares one program (the rows of `val` are the peak estimate, the log
    peak spin and the log width, whichever is climbed)."""
    return functools.partial(_peak_values_and_jacobian, free=free, inertia=inertia, density_mode=density_mode)


def _peak_values(z, base, ca, grid, accel, drag, t1, temp, rtol, level, *, free, inertia, density_mode):
    x, *_ = _decode(z, base, free, ca, density_mode)
    body = body_from_params(x, inertia)
    spins, ok = jax.vmap(_lane_spin, in_axes=(None, 0, None, None, None, None, None, None))(
        body, grid, accel, drag, t1, 8, rtol, diffrax.ForwardMode()
    )
    f_hat, s_hat = peak_estimate(spins, grid, temp)
    width = width_estimate(spins, grid, temp, level=level)
    return jnp.stack([f_hat, jnp.log(jnp.abs(s_hat)), jnp.log(width)]), (ok, spins)


@eqx.filter_jit
def _peak_values_and_jacobian(z, *args, free, inertia, density_mode):
    def values(zz):
        return _peak_values(zz, *args, free=free, inertia=inertia, density_mode=density_mode)

    jac, (val, (ok, spins)) = jax.jacfwd(lambda zz: (lambda v, aux: (v, (v, aux)))(*values(zz)), has_aux=True)(z)
    return val, jac, ok, spins


@eqx.filter_jit
def _design_sweep_jit(body, freqs, accel, drag, t1, rtol):
    return jax.vmap(_lane_spin, in_axes=(None, 0, None, None, None, None, None, None))(
        body, freqs, accel, drag, t1, 8, rtol, diffrax.RecursiveCheckpointAdjoint()
    )


def _design_sweep(body, freqs, accel, drag, t1, rtol):
    s, ok = _design_sweep_jit(body, jnp.asarray(freqs), jnp.asarray(accel), drag, jnp.asarray(t1), jnp.asarray(rtol))
    return np.asarray(s), np.asarray(ok)


@dataclasses.dataclass(frozen=True)
class Verification:
    """An independent verification sweep.

    **Fields:**

    - `freqs_hz`: grid (Hz); `spin`: spin rate at `t1` (rad/s), NaN in failed lanes;
        `ok`: per-lane solver success; `peak_hz`: grid frequency of the largest spin;
        `grid_step_hz`; `t1`: horizon (s); `method`: what computed it; `width_hz`: width
        of the spin curve at `width_level` x its maximum (`resonance_width`, Hz; NaN
        when that region reaches the grid ends).
    - `spin_error`: the sweep's per-lane estimate of the error of `spin` (rad/s, NaN in
        failed lanes; docs/accuracy.md); `sensitive`: lanes whose spin at `t1` is not
        computable to the sweep's `tol` (their spin is as much a property of the initial
        state as of the body).
    """

    freqs_hz: np.ndarray
    spin: np.ndarray
    ok: np.ndarray
    peak_hz: float
    grid_step_hz: float
    t1: float
    method: str
    width_hz: float = float("nan")
    spin_error: np.ndarray | None = None
    sensitive: np.ndarray | None = None


def verification_sweep(
    body: Rattleback,
    freqs_hz,
    *,
    accel_amplitude: float = 3.0,
    t1: float | None = None,
    drag=None,
    width_level: float = 0.5,
    method: str = "auto",
    tol: float | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    dtmax_periods: float = 0.1,
    max_steps: int | None = None,
    steps_per_period: float | None = None,
    dt_max: float | None = None,
) -> Verification:
    """Spin at `t1` against forcing frequency, by an independent route (`rattlejax.sweep`, Dopri8).

    Uses `rattlejax.sweep` (an adaptive method, Dopri8 by default): a different solver, tolerance and
    observable (spin at `t1`, not a window mean) from the design sweep of
    `refine_simulated_peak`. Failed lanes are kept, with `ok=False` and NaN spin.

    **Arguments:**

    - `body`: a `Rattleback`.
    - `freqs_hz`: grid (Hz), equally spaced.
    - `accel_amplitude`: m/s^2.
    - `t1`: horizon in s (default 100 periods of the grid's highest frequency; keeping
        `t1 * max(freqs_hz)` and the grid size the same lets `rattlejax.sweep` reuse
        its compiled program across targets).
    - `drag`: `AbstractDissipation` or `None`.
    - `method`, `tol`, `rtol`, `atol`, `dtmax_periods`, `max_steps`, `steps_per_period`,
        `dt_max`: the stepping options every batch function takes; here `"auto"` is
        adaptive Dopri8 and only adaptive methods run (a check by another solver than the
        design's fixed steps); `tol` is refused.
    - `width_level`: `width_hz` is the width at this fraction of the peak (`resonance_width`).

    **Returns:**

    A `Verification`.

    **Raises:**

    `ValueError` for a bad grid or amplitude.
    """
    f = np.asarray(freqs_hz, dtype=np.float64)
    if f.ndim != 1 or f.size < 2 or not np.all(f > 0) or not np.all(np.diff(f) > 0):
        raise ValueError("freqs_hz must be an increasing 1-D grid of positive frequencies (Hz), 2 points or more")
    if t1 is None:
        t1 = 100.0 / float(f.max())
    check_model(Model(body, base=Sinusoid(accel_amplitude, float(f.max())), drag=drag))
    plan = plan_stepping(
        "verification_sweep",
        method=method,
        tol=tol,
        rtol=rtol,
        atol=atol,
        dtmax_periods=dtmax_periods,
        max_steps=max_steps,
        steps_per_period=steps_per_period,
        dt_max=dt_max,
    )
    # drag=None as a zero QuadraticDrag: the same vector field, and one compiled sweep for
    # the conservative and the paper-drag verifications.
    drag = QuadraticDrag(0.0, 0.0) if drag is None else drag
    ds = sweep(
        body,
        f,
        accel_amplitude=accel_amplitude,
        t1=float(t1),
        drag=drag,
        method=plan.method,
        rtol=plan.rtol,
        atol=plan.atol,
        dtmax_periods=plan.dtmax_periods,
        max_steps=plan.max_steps,
        dt_max=plan.dt_max,
        chunk_size=int(f.size),
        progress=False,
    )
    s = np.asarray(ds["spin"].values, dtype=np.float64)
    ok = ~np.asarray(ds["failed"].values, dtype=bool)
    s = np.where(ok, s, np.nan)
    peak = float(f[np.nanargmax(s)]) if np.any(ok) else float("nan")
    ok.setflags(write=False)
    sensitive = np.array(ds["sensitive"].values, dtype=bool)
    sensitive.setflags(write=False)
    return Verification(
        _readonly(f),
        _readonly(s),
        ok,
        peak,
        float(f[1] - f[0]),
        float(t1),
        f"rattlejax.sweep dopri8 rtol={rtol:g}",
        resonance_width(f, s, width_level),
        _readonly(np.where(ok, np.asarray(ds["spin_error"].values, np.float64), np.nan)),
        sensitive,
    )
