"""Vertical platform excitations. Each adds its acceleration to gravity: $g_{app}(t) = g + a(t)$."""

from __future__ import annotations

import abc

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._checks import to_float64, values_repr


def direct_stage(fn, *args):
    """The default `stage` of `AbstractExcitation.stage_accels` and of
    `rattlejax._dynamics.field_components`: `fn(*args)`, no fusion barrier."""
    return fn(*args)


class AbstractExcitation(eqx.Module):
    """Vertical acceleration of the platform, upward positive, in m/s^2.

    Subclasses implement `accel(t)`. The dynamics only ever see the apparent gravity
    $g + $ `accel(t)` (paper section 3), so a new waveform needs nothing else.
    `peak_accel()` bounds $|a(t)|$ and is used to refuse excitations that would throw the
    body off the platform.
    """

    __repr__ = values_repr

    @abc.abstractmethod
    def accel(self, t: Float[ArrayLike, ""]) -> Float[Array, ""]:
        """Platform acceleration (m/s^2, upward) at time `t` (s)."""

    @abc.abstractmethod
    def peak_accel(self) -> Float[Array, ""]:
        """An upper bound of $|a(t)|$ over all t (m/s^2)."""

    def stage_table(self, dt, offsets: tuple[float, ...]):
        """What `stage_accels` needs that stays fixed over a run of equal steps `dt`
        (computed once, before the loop). Default: nothing."""
        return None

    def stage_accels(self, t, dt, offsets: tuple[float, ...], table, stage=direct_stage) -> tuple:
        """`accel(t + c dt)` for each `c` in `offsets` (the stage times of one step of a
        fixed-step Runge-Kutta method); `table` is `stage_table(dt, offsets)`.
        Subclasses may compute them more cheaply than one `accel` call each.

        `stage(fn, *args)` evaluates `fn(*args)`, in the fixed-step loop behind a fusion barrier
        (see `rattlejax._integrate`): wrap in it what several stages share, so that the
        compiler computes it once per step instead of once per stage."""
        return tuple(self.accel(t + c * dt) for c in offsets)


def _cos_sin(th):
    return jnp.cos(th), jnp.sin(th)


class Sinusoid(AbstractExcitation):
    r"""The paper's harmonic platform motion: $a(t) = A \cos(2\pi f t + \phi)$.

    With $A = A_0\omega_0^2$ this is the paper's $g_{c,app} = g_c + A_0\omega_0^2\cos\omega_0 t$.
    The paper holds $A = 3$ m/s^2 at every frequency.

    **Fields:**

    - `accel_amplitude`: $A$ in m/s^2.
    - `freq_hz`: $f$ in Hz.
    - `phase`: $\phi$ in rad (default 0, the paper's choice).

    Construction only converts the fields (a `TypeError` for non-numbers, so that a
    batch of sinusoids can be built under `vmap`); the frequency (> 0 Hz, finite) and
    the amplitude (below g) are checked where the excitation is used, by `simulate`
    and every other entry point (`rattlejax._validate.check_excitation`).
    """

    accel_amplitude: Float[Array, ""]
    freq_hz: Float[Array, ""]
    phase: Float[Array, ""]

    def __init__(self, accel_amplitude: ArrayLike, freq_hz: ArrayLike, phase: ArrayLike = 0.0):
        self.accel_amplitude = to_float64("accel_amplitude", accel_amplitude, "m/s^2")
        self.freq_hz = to_float64("freq_hz", freq_hz, "Hz")
        self.phase = to_float64("phase", phase, "rad")

    @classmethod
    def from_displacement(
        cls, displacement_amplitude: ArrayLike, freq_hz: ArrayLike, phase: ArrayLike = 0.0
    ) -> Sinusoid:
        r"""Sinusoid given by the platform's displacement amplitude $A_0$ (m).

        The acceleration amplitude is $A_0 (2\pi f)^2$; the platform position is
        $-A_0\cos(2\pi f t + \phi)$, so that its acceleration is the paper's
        $+A_0\omega_0^2\cos(\omega_0 t)$.
        """
        f = to_float64("freq_hz", freq_hz, "Hz")
        A0 = to_float64("displacement_amplitude", displacement_amplitude, "m")
        return cls(A0 * (2 * jnp.pi * f) ** 2, f, phase)

    def accel(self, t):
        return self.accel_amplitude * jnp.cos(2 * jnp.pi * self.freq_hz * t + self.phase)

    def stage_table(self, dt, offsets):
        # cos and sin of the stage offsets' phase advances, fixed over the run
        om = 2 * jnp.pi * self.freq_hz
        return tuple((jnp.cos(om * c * dt), jnp.sin(om * c * dt)) for c in offsets)

    def stage_accels(self, t, dt, offsets, table, stage=direct_stage):
        # one cosine and one sine per step: cos(th + d) = cos th cos d - sin th sin d;
        # behind the barrier, so that XLA does not recompute them in every stage's kernel
        th = 2 * jnp.pi * self.freq_hz * t + self.phase
        c0, s0 = stage(_cos_sin, th)
        A = self.accel_amplitude
        return tuple(A * c0 if c == 0.0 else A * (c0 * cd - s0 * sd) for c, (cd, sd) in zip(offsets, table))

    def peak_accel(self):
        return jnp.abs(self.accel_amplitude)
