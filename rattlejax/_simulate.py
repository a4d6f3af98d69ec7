"""Time integration of the rattleback model with diffrax."""

from __future__ import annotations

import typing

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._constants import PAPER_TILT
from ._lazy import LazyModule

if typing.TYPE_CHECKING:
    import diffrax
else:
    diffrax = LazyModule("diffrax")
from ._checks import check_int, check_scalar, check_state, check_times, is_traced
from ._contact import ContactSolution, check_contact_state, simulate_contact
from ._contact_law import is_coulomb
from ._dynamics import Model, spin_rate, vector_field
from ._integrate import STATUS_MEANINGS, SUCCESSFUL, Adaptive, Outcome, default_dtmax, integrate
from ._validate import check_model


def upright_state(
    tilt: tuple[float, float] | ArrayLike = PAPER_TILT,
    omega: tuple[float, float, float] | ArrayLike = (0.0, 0.0, 0.0),
) -> Float[Array, 6]:
    r"""The paper's initial condition: a slightly tilted upright body.

    $u = (t_1, t_2, -\sqrt{1 - t_1^2 - t_2^2})$, which for the default tilt is the
    paper's $(0.02, 0.02, -0.9996)$ made exactly unit.

    **Arguments:**

    - `tilt`: $(u_1, u_2)$, the horizontal components of the vertical in body axes
        (about the roll and pitch angles in rad for small values).
    - `omega`: initial angular velocity $(\omega_1, \omega_2, \omega_3)$ in rad/s. The
        spin rate is $n \approx \omega_3$ near upright.

    **Returns:**

    The state, shape (6,).

    **Raises:**

    `ValueError` if `tilt` is not finite or $t_1^2 + t_2^2 \ge 1$.
    """
    t = np.asarray(tilt, dtype=np.float64)
    w = np.asarray(omega, dtype=np.float64)
    if t.shape != (2,) or w.shape != (3,):
        raise ValueError(f"tilt must have shape (2,) and omega (3,), got {t.shape} and {w.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(w))):
        raise ValueError("tilt and omega must be finite")
    s = float(t @ t)
    if s >= 1.0:
        raise ValueError(f"tilt must satisfy tilt[0]^2 + tilt[1]^2 < 1, got {s!r}")
    return jnp.asarray(np.concatenate([w, t, [-np.sqrt(1.0 - s)]]))


class Solution(eqx.Module):
    """Result of `simulate`.

    **Fields:**

    - `ts`: save times (s), shape (n,).
    - `ys`: states, shape (n, 6).
    - `stats`: dict of solver statistics (`num_steps`, `num_accepted_steps`,
        `num_rejected_steps`, `max_steps`).
    - `result`: the diffrax `RESULTS` value (`rattlejax.LaneStatus` codes in sweeps).
    """

    ts: Float[Array, " n"]
    ys: Float[Array, "n 6"]
    stats: dict
    result: diffrax.RESULTS

    @property
    def spin(self) -> Float[Array, " n"]:
        """Spin rate $n = -\\omega\\cdot\\hat u$ at the save times (rad/s)."""
        return jax.vmap(spin_rate)(self.ys)


@eqx.filter_jit
@eqx.debug.assert_max_traces(max_traces=None)  # counts traces; tests assert one per structure
def solve_trajectory(field, args, y0, t0, t1, ts, stepping, max_steps, adjoint):
    """The jitted trajectory solve behind `simulate` and `simulate_attitude`."""
    return integrate(
        y0, t0=t0, t1=t1, args=args, stepping=stepping, field=field, ts=ts, max_steps=max_steps, adjoint=adjoint
    )


def _check_single_base(base) -> None:
    """`simulate` integrates one trajectory: a `Sinusoid` with arrays of amplitudes or
    frequencies is a batch (`jax.vmap` over `simulate`, or `sweep`)."""
    from ._excitation import Sinusoid

    if isinstance(base, Sinusoid):
        for name in ("accel_amplitude", "freq_hz", "phase"):
            x = getattr(base, name, None)
            if x is not None and np.ndim(x) > 0:
                raise ValueError(
                    f"simulate integrates one trajectory: the base's {name} must be a scalar, got shape "
                    f"{tuple(np.shape(x))}; for a batch, jax.vmap over simulate, or use rattlejax.sweep"
                )


def prepare_times(t0, t1, ts, n_save, validate: bool = True):
    """Save times for a trajectory: `ts` checked, or `n_save` points over $[t_0, t_1]$."""
    if validate:
        check_times(t0, t1)
    if ts is None:
        check_int("n_save", n_save, minimum=2)
        ts = jnp.linspace(t0, t1, int(n_save))
    ts = jnp.asarray(ts, dtype=jnp.float64)
    if validate and not is_traced(ts):
        tsn = np.asarray(ts)
        if tsn.ndim != 1 or tsn.size < 1:
            raise ValueError(f"ts must be a non-empty 1-D array of times in s, got shape {tsn.shape}")
        if not np.all(np.isfinite(tsn)):
            raise ValueError(f"ts must be finite, got {tsn[~np.isfinite(tsn)][0]!r}")
        if np.any(np.diff(tsn) < 0) or tsn[0] < float(t0) or tsn[-1] > float(t1):
            raise ValueError(f"ts must be non-decreasing inside [t0, t1] = [{float(t0)}, {float(t1)}] s")
    return ts


def check_solver_options(rtol, atol, max_steps) -> None:
    """Tolerances > 0 and a positive integer step limit."""
    check_int("max_steps", max_steps, minimum=1)
    r, a = np.asarray(rtol, dtype=np.float64), np.asarray(atol, dtype=np.float64)
    if not (np.all(np.isfinite(r)) and np.all(r > 0) and np.all(np.isfinite(a)) and np.all(a > 0)):
        raise ValueError(f"rtol and atol must be finite and > 0, got rtol={rtol!r}, atol={atol!r}")


def raise_on_failure(out: Outcome, max_steps: int) -> None:
    """`RuntimeError` with the lane status's message when a concrete solve failed."""
    if is_traced(out.status):
        return
    code = int(out.status)
    if code != SUCCESSFUL:
        raise RuntimeError(
            f"simulation failed: {STATUS_MEANINGS[code]} (after {int(out.num_steps)} steps, max_steps={max_steps})"
        )


def simulate(
    model: Model,
    y0: Float[ArrayLike, 6],
    t1: float,
    *,
    t0: float = 0.0,
    ts: Float[ArrayLike, " n"] | None = None,
    n_save: int = 1001,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    solver: diffrax.AbstractSolver | None = None,
    dtmax: float | None = None,
    max_steps: int = 1_000_000,
    adjoint: diffrax.AbstractAdjoint | None = None,
    throw: bool = True,
    validate: bool = True,
    max_transitions: int = 4096,
) -> Solution | ContactSolution:
    r"""Integrate the rattleback from `y0` over $[t_0, t_1]$ (diffrax, adaptive steps).

    $|\hat u| = 1$ is kept by the structure of the equations, not by projection:
    $\dot{\hat u} = \hat u\times\omega$ is orthogonal to $\hat u$, so $|\hat u|$ drifts only
    by the solver's local truncation error (about `rtol` per unit time; measured in
    `tests/test_simulate.py`).

    **Arguments:**

    - `model`: a `Model`.
    - `y0`: initial state $(\omega, \hat u)$, shape (6,), e.g. from `upright_state`.
    - `t1`: final time (s).
    - `t0`: initial time (s).
    - `ts`: save times (s); default `n_save` equally spaced points in $[t_0, t_1]$.
    - `n_save`: number of save points when `ts` is not given.
    - `rtol`, `atol`: tolerances of the PID step-size controller. The defaults (with
        Dopri8) conserve energy to about 1e-11 relative over 10 s and converge the
        paper's 10 s runs.
    - `solver`: a diffrax solver (default `diffrax.Dopri8()`).
    - `dtmax`: largest step (s); default a tenth of the excitation period for a
        `Sinusoid` base, so steps cannot skip over forcing cycles.
    - `max_steps`: step limit.
    - `adjoint`: diffrax adjoint (default `RecursiveCheckpointAdjoint`; use
        `diffrax.ForwardMode()` with `jax.jacfwd` for a few parameters).
    - `throw`: raise on failure (default). With `throw=False` a failure is reported in
        `Solution.result` instead.
    - `validate`: check the inputs first (default); set `False` only inside traced code.
    - `max_transitions`: with `CoulombContact`, how many mode changes to keep in
        `ContactSolution.transitions` (all are counted).

    With `model.contact = CoulombContact(mu, restitution)` the body may slip, fly and land
    (the platform may then shake harder than g): `y0` is a rolling state (touching,
    rolling) or a full state from `contact_state`; the integration is the event-driven
    adaptive Dopri8 of `rattlejax._contact` (`solver` and `adjoint` do not apply; forward
    mode derivatives go through it), and the result a `ContactSolution`.

    **Returns:**

    A `Solution` with `ts`, `ys`, `stats` and `result` (a `ContactSolution` with
    `CoulombContact`).

    **Raises:**

    - `ValueError` for invalid inputs (see `rattlejax._validate`), before compilation.
    - `RuntimeError` if the solver fails (step limit, non-finite state) and `throw`, with
        the `LaneStatus` message.
    """
    coulomb = is_coulomb(model.contact) if isinstance(model, Model) else False
    if validate:
        check_model(model)
        _check_single_base(model.base)
        if coulomb:
            check_contact_state(y0)
            check_int("max_transitions", max_transitions, minimum=1)
            for name, val in (("solver", solver), ("adjoint", adjoint)):
                if val is not None:
                    raise ValueError(
                        f"{name} does not apply with CoulombContact (its event-driven integrator is adaptive "
                        f"Dopri8, differentiated in forward mode), got {val!r}"
                    )
        else:
            check_state(y0)
        check_solver_options(rtol, atol, max_steps)
        if dtmax is not None and not is_traced(dtmax):
            check_scalar("dtmax", dtmax, "s")
            d = float(dtmax)
            if not d > 0:  # inf (no limit) is fine; 0, negative and NaN never finish
                raise ValueError(f"dtmax must be > 0 s (inf for no limit), got {dtmax!r} (valid range: (0, inf] s)")
    ts = prepare_times(t0, t1, ts, n_save, validate)
    if dtmax is None:
        dtmax = default_dtmax(model.base)
    if coulomb:
        return simulate_contact(
            model, y0, jnp.asarray(t0, jnp.float64), jnp.asarray(t1, jnp.float64), ts,
            rtol, atol, dtmax, int(max_steps), int(max_transitions), throw,
        )  # fmt: skip
    out = solve_trajectory(
        vector_field,
        model,
        jnp.asarray(y0, dtype=jnp.float64),
        jnp.asarray(t0, dtype=jnp.float64),
        jnp.asarray(t1, dtype=jnp.float64),
        ts,
        Adaptive(rtol, atol, dtmax, diffrax.Dopri8() if solver is None else solver),
        max_steps,
        adjoint,
    )
    if throw:
        raise_on_failure(out, max_steps)
    return Solution(out.ts, out.ys, solver_stats(out, max_steps), out.result)


def solver_stats(out: Outcome, max_steps: int) -> dict:
    return {
        "num_steps": out.num_steps,
        "num_accepted_steps": out.num_steps - out.num_rejected_steps,
        "num_rejected_steps": out.num_rejected_steps,
        "max_steps": max_steps,
    }
