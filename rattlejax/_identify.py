r"""Parameter identification from reported eigenvalues (paper section 4.3).

The paper prints neither the inertias nor $\delta$ of its rattlebacks, only a table
(mass, semi-axes) and eigenvalues. `identify` finds the body parameters that reproduce
reported numbers by least squares on residuals scaled by each number's printed
precision,

$$r_i(p) = \frac{q_i(p) - v_i}{\epsilon_i},\qquad \epsilon_i = \tfrac12\,\text{unit of the
last printed digit of } v_i,$$

so $|r_i| \le 1$ means "rounds to the printed value". The uncertainty of each parameter
is how far it can move while every fitted number stays within its rounding: the
interval $[\min p_k, \max p_k]$ subject to $|r_i(p)| \le 1$ for all $i$, computed on the
linearisation of $r$ at the optimum (a linear programme), and checked by evaluating
the nonlinear residuals at the interval ends.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
from collections.abc import Mapping
from decimal import Decimal, InvalidOperation

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import least_squares

from ._body import Rattleback
from ._checks import check_int, check_positive
from ._constants import G
from ._dynamics import Model
from ._linear import jacobian, lambda_squared, spin_sensitivity, upright_spin_state
from ._validate import check_body

PARAMETER_NAMES = ("mass", "a1", "a2", "a3", "delta", "com_offset", "I11", "I22", "I33")
INERTIA_MODELS = ("solid_ellipsoid", "semi_ellipsoid", "principal")
_MODES = ("coupled", "uncoupled", "fast", "slow")
_PARTS = ("imag", "real", "freq_hz")
_POSITIVE = ("mass", "a1", "a2", "a3", "I11", "I22", "I33")
_UNITS = {
    "mass": "kg",
    "a1": "m",
    "a2": "m",
    "a3": "m",
    "delta": "rad",
    "com_offset": "m",
    "I11": "kg m^2",
    "I22": "kg m^2",
    "I33": "kg m^2",
}


def _is_real(x) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_))


def _model_parameters(inertia: str) -> tuple:
    """The parameters that the inertia model uses (the others are ignored by it)."""
    if inertia == "principal":
        return PARAMETER_NAMES
    if inertia == "semi_ellipsoid":  # h = 3 a3 / 8 is fixed by the shape
        return ("mass", "a1", "a2", "a3", "delta")
    return ("mass", "a1", "a2", "a3", "delta", "com_offset")


def printed(text: str | float) -> tuple[float, float]:
    """Value and rounding half-width of a number as printed, e.g. `"63.225"` -> (63.225, 5e-4).

    `"4.7e-2"` gives (0.047, 5e-4); `".006"` gives (0.006, 5e-4). A float is converted
    with `repr`, so pass strings to keep trailing zeros (`"1.0e-2"`).

    **Raises:**

    - `ValueError` if `text` is not a finite number.
    - `TypeError` if `text` is neither a string nor a real number.
    """
    if not (isinstance(text, str) or _is_real(text)):
        raise TypeError(f"printed number must be a string such as '63.225' or a real number, got {text!r}")
    s = text if isinstance(text, str) else repr(float(text))
    try:
        d = Decimal(s.strip())
    except InvalidOperation:
        raise ValueError(f"not a printed number: {text!r}") from None
    if not d.is_finite():
        raise ValueError(f"printed number must be finite, got {text!r}")
    exp = d.as_tuple().exponent
    return float(d), 0.5 * 10.0**exp  # pyright: ignore[reportOperatorIssue]  # finite: an int exponent


@dataclasses.dataclass(frozen=True)
class Observation:
    """A reported number and its precision.

    **Fields:**

    - `value`: the number.
    - `half_width`: half a unit of its last printed digit (or any stated tolerance).
    - `kind`: `"eigenvalue"`, or a parameter name (`"a2"`, `"mass"`, ...) for a table entry.
    - `mode`: for eigenvalues, `"coupled"`, `"uncoupled"` (paper's labelling, see
        `modes`), `"fast"` or `"slow"`.
    - `part`: `"imag"` (rad/s), `"real"` (1/s) or `"freq_hz"` (Hz).
    - `spin`: spin rate $n$ (rad/s) of the upright linearisation state.
    - `label`: free text for reports (e.g. `"paper eq. ratt1_.5"`).
    """

    value: float
    half_width: float
    kind: str = "eigenvalue"
    mode: str = "coupled"
    part: str = "imag"
    spin: float = 0.0
    label: str = ""

    def __post_init__(self):
        for name in ("value", "half_width", "spin"):
            if not _is_real(getattr(self, name)):
                raise TypeError(f"Observation {name} must be a real number, got {getattr(self, name)!r}")
        for name in ("kind", "mode", "part", "label"):
            if not isinstance(getattr(self, name), str):
                raise TypeError(f"Observation {name} must be a string, got {getattr(self, name)!r}")
        if not (math.isfinite(self.value) and math.isfinite(self.half_width) and self.half_width > 0):
            raise ValueError(
                f"Observation needs a finite value and half_width > 0, got {self.value!r}, {self.half_width!r}"
            )
        if self.kind != "eigenvalue" and self.kind not in PARAMETER_NAMES:
            raise ValueError(f"kind must be 'eigenvalue' or one of {PARAMETER_NAMES}, got {self.kind!r}")
        if self.mode not in _MODES:
            raise ValueError(f"mode must be one of {_MODES}, got {self.mode!r}")
        if self.part not in _PARTS:
            raise ValueError(f"part must be one of {_PARTS}, got {self.part!r}")
        if not math.isfinite(self.spin):
            raise ValueError(f"spin must be finite, got {self.spin!r}")

    def describe(self) -> str:
        if self.label:
            return self.label
        if self.kind != "eigenvalue":
            return f"table {self.kind}"
        return f"{self.part} {self.mode} at n={self.spin:g} rad/s"


def eigenvalue(text: str | float, mode: str, part: str = "imag", spin: float = 0.0, label: str = "") -> Observation:
    """An eigenvalue observation from its printed value, e.g. `eigenvalue("-.4558", "coupled", "real", 0.5)`."""
    v, hw = printed(text)
    if not _is_real(spin):
        raise TypeError(f"spin must be a real number in rad/s, got {spin!r}")
    return Observation(v, hw, "eigenvalue", mode, part, float(spin), label)


def table(name: str, text: str | float, label: str = "") -> Observation:
    """A table entry (parameter `name` in SI units) from its printed value, e.g. `table("a2", "0.268")`."""
    v, hw = printed(text)
    return Observation(v, hw, name, label=label)


def body_from_parameters(p: dict, inertia: str = "solid_ellipsoid") -> Rattleback:
    r"""Build a `Rattleback` from named parameters.

    **Arguments:**

    - `p`: dict with `mass` (kg), `a1`, `a2`, `a3` (m), `delta` (rad), optional
        `com_offset` (m, default 0); for `inertia="principal"` also `I11`, `I22`,
        `I33` (kg m^2).
    - `inertia`: `"solid_ellipsoid"` (homogeneous ellipsoid, $h$ and $\delta$ as ballast,
        the paper's model), `"semi_ellipsoid"` (homogeneous half ellipsoid, flat face up:
        centre of mass $3a_3/8$ below the centre, so $h = 3a_3/8$ and the moments about
        it are the ellipsoid's less $M h^2$ about the horizontal axes; `com_offset` is
        ignored), or `"principal"` (moments given).

    **Returns:**

    A `Rattleback`.

    **Raises:**

    `ValueError` for an unknown `inertia` or a missing parameter, `TypeError` if `p`
    is not a dict. The body's physics is not checked here (this runs inside the fit);
    use `rattlejax.check_body` on the result.
    """
    if inertia not in INERTIA_MODELS:
        raise ValueError(f"inertia must be one of {INERTIA_MODELS}, got {inertia!r}")
    if not isinstance(p, Mapping):
        raise TypeError(f"p must be a dict of body parameters, got {type(p).__name__}")
    need = ("mass", "a1", "a2", "a3", "delta") + (("I11", "I22", "I33") if inertia == "principal" else ())
    missing = [k for k in need if k not in p]
    if missing:
        raise ValueError(f"p lacks the parameters {missing} (inertia model {inertia!r})")
    a = jnp.stack([jnp.asarray(p[k], jnp.float64) for k in ("a1", "a2", "a3")])
    M = jnp.asarray(p["mass"], jnp.float64)
    h = jnp.asarray(p.get("com_offset", 0.0), jnp.float64)
    if inertia == "solid_ellipsoid":
        return Rattleback.solid_ellipsoid(M, a, p["delta"], h)
    if inertia == "semi_ellipsoid":
        h = 3.0 * a[2] / 8.0
        a2 = a**2
        I = M / 5.0 * jnp.stack([a2[1] + a2[2], a2[0] + a2[2], a2[0] + a2[1]]) - M * h**2 * jnp.array([1.0, 1.0, 0.0])
        return Rattleback(M, a, I, p["delta"], h)
    return Rattleback(M, a, jnp.stack([jnp.asarray(p[k], jnp.float64) for k in ("I11", "I22", "I33")]), p["delta"], h)


def _spin_block_eigs(body, g, spin):
    """Oscillatory eigenvalues (Im > 0) at upright spin: (fast, slow), from the 4x4 block."""
    y = upright_spin_state(spin)
    idx = jnp.array([0, 1, 3, 4])
    J = jacobian(Model(body, g=g), y)[idx][:, idx]
    lam = jnp.linalg.eigvals(J)
    order = jnp.argsort(-jnp.imag(lam))
    return lam[order[0]], lam[order[1]]


@jax.jit
def _coupled_is_fast_jit(body, g):
    l2a, l2b, _ = lambda_squared(body, g)  # l2b is the faster (more negative) root
    sens = spin_sensitivity(body, g, jnp.stack([l2b, l2a]))  # one Jacobian for both, as mode_frequencies
    return jnp.abs(sens[0]) >= jnp.abs(sens[1])


def _coupled_is_fast(body, g) -> bool:
    """The paper's labelling at rest (as `mode_frequencies`): is the coupled mode the faster one?"""
    return bool(_coupled_is_fast_jit(body, jnp.asarray(g, jnp.float64)))


def _evaluate(struct, obs_value, obs_hw, p: dict, inertia: str, g, coupled_fast):
    r"""Model values and scaled residuals of the observations described by `struct`.

    `struct` is a tuple of `(kind, mode, part, spin)` per observation (the part that
    decides the computation); `obs_value`, `obs_hw` hold the printed values and
    half-widths as arrays, so one compiled function serves any numbers of that shape.

    Rest frequencies are compared through their squares, $r = (\omega^2 - v^2)/(2 v\epsilon)$,
    which equals $(\omega - v)/\epsilon$ to first order but stays smooth where a start
    guess has $\omega = 0$ (the paper-I table, $a_2 = a_3$).
    """
    body = None
    rest = None
    spin_eigs = {}
    values, res = [], []
    for i, (kind, mode, part, spin) in enumerate(struct):
        val, hw = obs_value[i], obs_hw[i]
        if kind != "eigenvalue":
            v = 3.0 * jnp.asarray(p["a3"]) / 8.0 if (kind == "com_offset" and inertia == "semi_ellipsoid") else p[kind]
            v = jnp.asarray(v, jnp.float64)
            values.append(v)
            res.append((v - val) / hw)
            continue
        if body is None:
            body = body_from_parameters(p, inertia)
        fast = {"fast": True, "slow": False, "coupled": coupled_fast, "uncoupled": ~coupled_fast}[mode]
        if spin == 0.0:
            if part == "real":
                v = jnp.zeros(())  # conservative upright body at rest: Re lambda = 0
                values.append(v)
                res.append((v - val) / hw)
                continue
            if rest is None:
                l2a, l2b, _ = lambda_squared(body, g)
                rest = (-jnp.real(l2b), -jnp.real(l2a))  # omega^2 of (fast, slow)
            w2 = jnp.where(fast, rest[0], rest[1])
            if part == "freq_hz":
                w2 = w2 / (2 * jnp.pi) ** 2
            values.append(jnp.sqrt(jnp.abs(w2)) * jnp.sign(w2))
            res.append((w2 - val**2) / (2 * val * hw))
            continue
        if spin not in spin_eigs:
            spin_eigs[spin] = _spin_block_eigs(body, g, jnp.asarray(spin, jnp.float64))
        lam = jnp.where(fast, spin_eigs[spin][0], spin_eigs[spin][1])
        v = jnp.real(lam) if part == "real" else jnp.imag(lam) / (2 * jnp.pi) if part == "freq_hz" else jnp.imag(lam)
        values.append(v)
        res.append((v - val) / hw)
    return jnp.stack(values), jnp.stack(res)


def _params_of(y, data, free, pos):
    """Body parameters from the unknowns: log(p/p0) for positive ones, (p - p0)/scale otherwise."""
    p = dict(data["base"])
    for i, k in enumerate(free):
        p[k] = data["base"][k] * jnp.exp(y[i]) if pos[i] else data["base"][k] + data["lin_scale"][i] * y[i]
    return p


@functools.lru_cache(maxsize=64)
def _compiled(struct, free, inertia):
    """One jitted function per observation structure, free set and inertia model.

    It returns `(values, residuals, d residuals / d y)` for all observations; the
    numbers themselves, the starting point, gravity and the labelling are arguments,
    so a second fit of the same shape (another start, the CLI's `--paper I` after the
    tests' own) does not recompile.
    """
    pos = tuple(k in _POSITIVE for k in free)

    def f(y, data):
        return _evaluate(
            struct, data["value"], data["hw"], _params_of(y, data, free, pos), inertia, data["g"], data["cf"]
        )

    @jax.jit
    def value_and_jac(y, data):
        vals, res = f(y, data)
        return vals, res, jax.jacfwd(lambda yy: f(yy, data)[1])(y)

    return value_and_jac


@dataclasses.dataclass(frozen=True)
class Identification:
    """Result of `identify`.

    **Fields:**

    - `parameters`: dict of all body parameters (free ones fitted), SI units.
    - `free`: names of the fitted parameters.
    - `interval`: dict name -> (low, high): the range of each free parameter over which
        every fitted observation still rounds to its printed value (linearised);
        `(nan, nan)` if no such parameters exist, `(-inf, inf)` if unbounded.
    - `interval_check`: largest $|r_i|$ of the fitted observations, evaluated with the
        full nonlinear model at the interval ends (about 1 when the linearisation holds).
    - `consistent`: whether the optimum reproduces every fitted observation within its
        rounding ($\\max |r_i| \\le 1$).
    - `fitted`, `predicted`: tuples of `(observation, model value, r)`; `r` in
        half-widths ($|r| \\le 1$: rounds to the printed value).
    - `body`: the identified `Rattleback`.
    - `inertia`: the inertia model used.
    - `converged`: whether the least-squares solver met a tolerance (not a step limit).
    - `label_consistent`: whether the paper's coupled/uncoupled labelling of the
        identified body agrees with the one the fit assumed.
    - `coupled_is_fast`: the labelling used (coupled mode = faster mode).
    - `admissible`: whether the identified body is physically possible
        (`rattlejax.check_body`: positive moments obeying the triangle inequalities, the
        centre of mass inside the body); `admissibility` says why not, else "".
    - `n_fitted`, `n_free`: counts; `n_fitted - n_free` is the number of
        over-determining (checking) observations inside the fit.
    """

    parameters: dict
    free: tuple
    interval: dict
    interval_check: float
    consistent: bool
    fitted: tuple
    predicted: tuple
    body: Rattleback
    inertia: str
    converged: bool
    label_consistent: bool = True
    coupled_is_fast: bool = True
    admissible: bool = True
    admissibility: str = ""

    @property
    def n_fitted(self) -> int:
        return len(self.fitted)

    @property
    def n_free(self) -> int:
        return len(self.free)

    def summary(self) -> str:
        """A plain-text report."""
        lines = [
            f"inertia model {self.inertia}; free {', '.join(self.free)}; "
            f"{self.n_fitted} fitted numbers, {len(self.predicted)} predictions; "
            f"consistent={self.consistent}, converged={self.converged}"
        ]
        if not self.admissible:
            lines.append(f"  WARNING: the identified body is not physically possible: {self.admissibility}")
        for k in self.free:
            lo, hi = self.interval[k]
            lines.append(f"  {k:>10s} = {self.parameters[k]:.8g}  in [{lo:.8g}, {hi:.8g}]")
        for title, rows in (("fitted", self.fitted), ("predicted", self.predicted)):
            for o, v, r in rows:
                lines.append(f"  {title:9s} {o.describe():40s} printed {o.value:<10g} model {v:.6g}  r={r:+.3f}")
        return "\n".join(lines)


def identify(
    observations,
    free,
    initial: dict,
    *,
    predict=(),
    inertia: str = "solid_ellipsoid",
    g: float = G,
    rtol: float = 1e-9,
    atol: float = 1e-9,
    max_steps: int = 256,
) -> Identification:
    r"""Fit body parameters to reported numbers by least squares (Levenberg-Marquardt).

    The residuals and their forward-mode Jacobian are one jitted function, compiled once
    per problem shape (observation kinds, free set, inertia model) and reused by later
    calls; the solver is MINPACK's Levenberg-Marquardt (`scipy.optimize.least_squares`,
    `method="lm"`; `"trf"` when there are fewer observations than free parameters).

    **Arguments:**

    - `observations`: `Observation`s to fit (see `eigenvalue`, `table`).
    - `free`: names of the parameters to fit (subset of `PARAMETER_NAMES`).
    - `initial`: dict with a value for every parameter the inertia model needs
        (`body_from_parameters`): the starting guesses of the free ones and the fixed
        values of the others (SI units).
    - `predict`: further `Observation`s, not fitted, reported as predictions.
    - `inertia`: `"solid_ellipsoid"`, `"semi_ellipsoid"` or `"principal"`.
    - `g`: gravity in m/s^2.
    - `rtol`: relative tolerance on the unknowns and on the sum of squares (scipy's
        `xtol`, `ftol`); the unknowns are log(p/p0) for positive parameters and
        (p - p0)/a3 (or p - p0 in rad for delta) otherwise.
    - `atol`: tolerance on the gradient (scipy's `gtol`).
    - `max_steps`: most residual evaluations (scipy's `max_nfev`).

    **Returns:**

    An `Identification`.

    **Raises:**

    - `TypeError` for observations that are not `Observation`s, an `initial` that is
        not a dict of real numbers, or a non-integer `max_steps`.
    - `ValueError` for unknown, repeated or missing parameter names, a free parameter
        or table entry the inertia model does not use, no observations, a rest
        frequency that is not > 0, a starting body that is not physically possible
        (`rattlejax.check_body`), non-positive `g`, `rtol` or `atol`, or a non-finite
        starting residual.
    """
    if isinstance(observations, Observation):
        observations = (observations,)
    if isinstance(predict, Observation):
        predict = (predict,)
    observations = tuple(observations)
    predict = tuple(predict)
    free = (free,) if isinstance(free, str) else tuple(free)
    if not observations:
        raise ValueError("observations must not be empty")
    for what, obs_list in (("observations", observations), ("predict", predict)):
        for o in obs_list:
            if not isinstance(o, Observation):
                raise TypeError(
                    f"{what} must hold Observation objects (rattlejax.eigenvalue_observation, "
                    f"rattlejax.table_observation), got {type(o).__name__}: {o!r}"
                )
    if inertia not in INERTIA_MODELS:
        raise ValueError(f"inertia must be one of {INERTIA_MODELS}, got {inertia!r}")
    if not free:
        raise ValueError("free must name at least one parameter")
    used = _model_parameters(inertia)
    for k in free:
        if k not in PARAMETER_NAMES:
            raise ValueError(f"unknown free parameter {k!r}; valid: {PARAMETER_NAMES}")
        if k not in used:
            raise ValueError(
                f"free parameter {k!r} is not used by the inertia model {inertia!r} (it uses {', '.join(used)}); "
                "fitting it would leave it undetermined"
            )
    if len(set(free)) != len(free):
        raise ValueError(f"free names a parameter twice: {free}")
    for o in observations + predict:
        if (
            o.kind != "eigenvalue"
            and o.kind not in used
            and not (o.kind == "com_offset" and inertia == "semi_ellipsoid")
        ):
            raise ValueError(
                f"the table entry {o.kind!r} is not a parameter of the inertia model {inertia!r} "
                f"(it uses {', '.join(used)})"
            )
        if o.kind == "eigenvalue" and o.spin == 0.0 and o.part != "real" and not o.value > 0:
            raise ValueError(
                f"a rest frequency ({o.describe()}) must be > 0 (the upper root of a conjugate pair), got {o.value!r}"
            )
    if not isinstance(initial, Mapping):
        raise TypeError(f"initial must be a dict of starting values, got {type(initial).__name__}")
    unknown = sorted(k for k in initial if k not in PARAMETER_NAMES)
    if unknown:
        raise ValueError(f"initial has unknown parameters {unknown}; valid: {PARAMETER_NAMES}")
    need = {"mass", "a1", "a2", "a3", "delta"} | ({"I11", "I22", "I33"} if inertia == "principal" else set())
    missing = sorted(need - set(initial))
    if missing:
        raise ValueError(f"initial lacks values for {missing} (inertia model {inertia!r})")
    for k in free:
        if k not in initial and k != "com_offset":
            raise ValueError(f"initial has no starting guess for free parameter {k!r}")
    base = {}
    for k, v in initial.items():
        if not (_is_real(v) or (np.ndim(v) == 0 and np.asarray(v).dtype.kind in "iuf")):
            raise TypeError(f"initial[{k!r}] must be a real number in {_UNITS[k]}, got {v!r}")
        base[k] = float(v)
        if not math.isfinite(base[k]):
            raise ValueError(f"initial[{k!r}] must be finite, got {base[k]!r} {_UNITS[k]}")
    base.setdefault("com_offset", 0.0)
    for k in free:
        if k in _POSITIVE and not base[k] > 0:
            raise ValueError(f"starting guess of {k} must be > 0, got {base[k]!r}")
    try:
        check_body(body_from_parameters(base, inertia), warn_unstable=False)
    except ValueError as e:
        raise ValueError(f"the starting values in initial do not describe a possible body: {e}") from None
    check_positive("g", g, "m/s^2")
    check_positive("rtol", rtol)
    check_positive("atol", atol)
    check_int("max_steps", max_steps, 1)
    # Unknowns: log(p / p0) for positive parameters, (p - p0) / a3 for delta and h, so
    # that a step cannot flip a sign and all unknowns are of order one.
    pos = tuple(k in _POSITIVE for k in free)
    all_obs = observations + predict
    n_fit = len(observations)
    struct = tuple((o.kind, o.mode, o.part, float(o.spin)) for o in all_obs)
    value_and_jac = _compiled(struct, free, inertia)
    data = {
        "base": {k: jnp.asarray(v, jnp.float64) for k, v in base.items()},
        "lin_scale": jnp.asarray([1.0 if k == "delta" else base["a3"] for k in free], jnp.float64),
        "value": jnp.asarray([o.value for o in all_obs], jnp.float64),
        "hw": jnp.asarray([o.half_width for o in all_obs], jnp.float64),
        "g": jnp.asarray(g, jnp.float64),
    }

    def call(y, cf):
        vals, res, jac = value_and_jac(jnp.asarray(y, jnp.float64), {**data, "cf": jnp.asarray(cf)})
        return np.asarray(vals), np.asarray(res), np.asarray(jac)

    def params(y):
        return {k: float(v) for k, v in _params_of(jnp.asarray(y, jnp.float64), data, free, pos).items()}

    def label(y) -> bool:
        return _coupled_is_fast(body_from_parameters(params(y), inertia), data["g"])

    y0 = np.zeros(len(free))
    coupled_fast = label(y0)
    tried = []
    for _ in range(2):  # the labelling at a degenerate start may be wrong: then try the other one
        r0 = call(y0, coupled_fast)[1][:n_fit]
        if not np.all(np.isfinite(r0)):
            raise ValueError(f"the starting guess gives non-finite residuals {r0}; choose another start")
        # MINPACK Levenberg-Marquardt on the jitted residual and its forward-mode
        # Jacobian: one compile per problem shape (optimistix's LM traced the residual,
        # a Jacobian of eigenvalues of an autodiff Jacobian, several times over and took
        # about 5x longer to compile than to solve).
        sol = least_squares(
            lambda yy, cf=coupled_fast: call(yy, cf)[1][:n_fit],
            y0,
            jac=lambda yy, cf=coupled_fast: call(yy, cf)[2][:n_fit],
            method="lm" if n_fit >= len(free) else "trf",
            xtol=rtol,
            ftol=rtol,
            gtol=atol,
            max_nfev=max_steps,
        )
        y = sol.x
        converged = bool(sol.status > 0)
        rr = call(y, coupled_fast)[1][:n_fit]
        same = label(y) == coupled_fast
        tried.append((float(np.sum(rr**2)), same, y, converged, coupled_fast))
        if same and np.all(np.isfinite(rr)) and np.max(np.abs(rr)) <= 1.0:
            break
        coupled_fast = not coupled_fast
    # keep the best self-consistent fit (or the best fit if none is)
    cands = [t for t in tried if t[1]] or tried
    _, label_consistent, y, converged, coupled_fast = min(cands, key=lambda t: t[0])
    vals, r_all, G = call(y, coupled_fast)
    r, G = r_all[:n_fit], G[:n_fit]
    p_raw = params(y)
    p = dict(p_raw)
    if "delta" in free:  # the inertia matrix has period pi in delta
        p["delta"] = float((p["delta"] + np.pi / 2) % np.pi - np.pi / 2)

    # Linearised feasibility intervals: min/max y_k subject to -1 <= r + G dy <= 1.
    shift = {k: p[k] - p_raw[k] for k in free}

    def to_param(k, yk):
        yy = np.array(y, dtype=np.float64)
        yy[free.index(k)] = yk
        return params(yy)[k] + shift[k]

    interval, check = _intervals(G, r, np.asarray(y), to_param, free, lambda yy: call(yy, coupled_fast)[1][:n_fit])

    def rows(obs_list, offset):
        return tuple(
            (o, float(v), (float(v) - o.value) / o.half_width)
            for o, v in zip(obs_list, vals[offset : offset + len(obs_list)])
        )

    body = body_from_parameters(p, inertia)
    try:
        check_body(body, warn_unstable=False)
        admissibility = ""
    except ValueError as e:
        admissibility = str(e)
    return Identification(
        parameters=p,
        free=free,
        interval=interval,
        interval_check=check,
        consistent=bool(np.max(np.abs(r)) <= 1.0),
        fitted=rows(observations, 0),
        predicted=rows(predict, n_fit),
        body=body,
        inertia=inertia,
        converged=converged,
        label_consistent=bool(label_consistent),
        coupled_is_fast=bool(coupled_fast),
        admissible=not admissibility,
        admissibility=admissibility,
    )


def _intervals(G, r, y, to_param, free, resid):
    from scipy.optimize import linprog

    n = len(free)
    # column scaling: the LP works in z = dy * |G_k| (well conditioned), dy = z / |G_k|
    cn = np.linalg.norm(G, axis=0)
    cn = np.where(cn > 0, cn, 1.0)
    G = G / cn
    A = np.vstack([G, -G])
    b = np.concatenate([1.0 - r, 1.0 + r])
    out, worst = {}, 0.0
    for k in range(n):
        ends = []
        for sign in (1.0, -1.0):
            c = np.zeros(n)
            c[k] = sign
            res = linprog(c, A_ub=A, b_ub=b, bounds=[(None, None)] * n, method="highs")
            if res.status == 3:
                ends.append(-sign * np.inf)
            elif res.status != 0:
                ends.append(np.nan)
            else:
                yy = y + res.x / cn
                ends.append(to_param(free[k], yy[k]))
                worst = max(worst, float(np.max(np.abs(resid(yy)))))
        out[free[k]] = (float(min(ends)), float(max(ends))) if not np.any(np.isnan(ends)) else (np.nan, np.nan)
    return out, worst
