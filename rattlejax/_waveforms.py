r"""Platform excitations beyond a pure sinusoid: tones, periodic waves, random vibration, records.

Every class here is an `AbstractExcitation`: the dynamics only see $g + a(t)$. Each
carries a `max_freq_hz` (the highest frequency in the signal, Hz) from which
`simulate` picks its default `dtmax` (a tenth of the shortest period), and a
`peak_accel()` that is a true upper bound of $|a(t)|$, so that `simulate` can refuse a
waveform that would throw the body off the platform.
"""

from __future__ import annotations

import csv
import os

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._checks import as_real, check_bool, check_int, check_positive
from ._excitation import AbstractExcitation

#: Most tones a `RandomVibration` may hold (band width x period): a bound on memory and on
#: the time its peak bound takes to compute.
MAX_TONES = 100_000


def _f64(x):
    return jnp.asarray(x, dtype=jnp.float64)


def _as_1d(name, x, *, positive=False, nonneg=False):
    a = as_real(name, x)
    if a is None:
        raise TypeError(f"{name} must be concrete numbers: waveforms are built outside jit/vmap")
    a = np.atleast_1d(a)
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {float(a[~np.isfinite(a)][0])!r}")
    if positive and np.any(a <= 0):
        raise ValueError(f"{name} must be > 0 Hz, got {float(a[a <= 0][0])!r} Hz (valid range: (0, inf) Hz)")
    if nonneg and np.any(a < 0):
        raise ValueError(f"{name} must be >= 0, got {float(a[a < 0][0])!r} (valid range: [0, inf))")
    return a


def _tone_sum(t, amps, freqs, phases):
    return jnp.sum(amps * jnp.cos(2 * jnp.pi * freqs * t + phases))


def _periodic_peak(amps, freqs, phases, period, n_per_period=None):
    """Rigorous bound of max|sum A cos(2 pi f t + phi)| for a sum that repeats with `period`.

    Samples one period on a grid of spacing dt. At an extremum t* of a, a'(t*) = 0 and the
    nearest sample s is within dt/2, so |a(t*)| - |a(s)| <= (dt/2)^2/2 max|a''| with
    max|a''| <= sum |A| (2 pi f)^2: adding that term gives a strict upper bound.
    """
    curv = float(np.sum(np.abs(amps) * (2 * np.pi * freqs) ** 2))
    if n_per_period is None:
        n_per_period = int(min(max(64 * period * float(np.max(freqs)), 2048), 2_000_000))
    t = np.linspace(0.0, period, n_per_period, endpoint=False)
    dt = period / n_per_period
    peak = 0.0
    for i in range(0, t.size, 65536):  # chunks keep memory small for many tones
        tt = t[i : i + 65536, None]
        a = np.cos(2 * np.pi * freqs[None, :] * tt + phases[None, :]) @ amps
        peak = max(peak, float(np.max(np.abs(a))))
    return min(peak + dt**2 / 8 * curv, float(np.sum(np.abs(amps))))


class MultiTone(AbstractExcitation):
    r"""A sum of tones: $a(t) = \sum_i A_i\cos(2\pi f_i t + \phi_i)$.

    A single tone is exactly the paper's `Sinusoid` (same formula, same default
    `dtmax`, same `peak_accel`).

    **Fields:**

    - `accel_amplitudes`: $A_i$ in m/s^2, shape (n,).
    - `freq_hz`: $f_i$ in Hz, shape (n,).
    - `phases`: $\phi_i$ in rad, shape (n,).
    """

    accel_amplitudes: Float[Array, " n"]
    freq_hz: Float[Array, " n"]
    phases: Float[Array, " n"]

    def __init__(self, accel_amplitudes: ArrayLike, freq_hz: ArrayLike, phases: ArrayLike = 0.0):
        """**Arguments:**

        - `accel_amplitudes`: tone amplitudes $A_i$ (m/s^2).
        - `freq_hz`: tone frequencies $f_i$ (Hz, > 0).
        - `phases`: phases $\\phi_i$ (rad), a scalar is broadcast.

        **Raises:**

        `ValueError` for empty, non-finite or mismatched arrays or frequencies <= 0.
        """
        A = _as_1d("accel_amplitudes", accel_amplitudes)
        f = _as_1d("freq_hz", freq_hz, positive=True)
        p = _as_1d("phases", phases)
        if p.size == 1:
            p = np.full(f.shape, p[0])
        if not (A.shape == f.shape == p.shape):
            raise ValueError(
                f"accel_amplitudes, freq_hz and phases must have the same length, got {A.size}, {f.size}, {p.size}"
            )
        self.accel_amplitudes = _f64(A)
        self.freq_hz = _f64(f)
        self.phases = _f64(p)

    @property
    def max_freq_hz(self):
        """Highest tone frequency (Hz)."""
        return jnp.max(self.freq_hz)

    @property
    def rms(self):
        """RMS acceleration (m/s^2) for distinct frequencies: $\\sqrt{\\sum A_i^2/2}$."""
        return jnp.sqrt(jnp.sum(self.accel_amplitudes**2) / 2)

    def accel(self, t):
        return _tone_sum(t, self.accel_amplitudes, self.freq_hz, self.phases)

    def peak_accel(self):
        return jnp.sum(jnp.abs(self.accel_amplitudes))


class PeriodicWave(AbstractExcitation):
    r"""A periodic, non-sinusoidal wave given by its harmonics.

    $a(t) = \sum_{k=1}^{K} A_k \cos(2\pi k f_0 t + \phi_k)$, zero mean (a platform cannot
    accelerate in one direction for ever). Build one from its harmonics, or with
    `square` / `clipped_sine`.

    **Fields:**

    - `fundamental_hz`: $f_0$ (Hz).
    - `harmonic_amplitudes`: $A_k$ (m/s^2), shape (K,), for harmonics 1..K.
    - `harmonic_phases`: $\phi_k$ (rad), shape (K,).
    - `peak`: max of $|a(t)|$ over a period, computed at construction (m/s^2), a strict
        upper bound.
    """

    fundamental_hz: Float[Array, ""]
    harmonic_amplitudes: Float[Array, " K"]
    harmonic_phases: Float[Array, " K"]
    peak: Float[Array, ""]

    def __init__(self, fundamental_hz: float, harmonic_amplitudes: ArrayLike, harmonic_phases: ArrayLike = 0.0):
        """**Arguments:**

        - `fundamental_hz`: $f_0$ in Hz (> 0).
        - `harmonic_amplitudes`: amplitudes of harmonics 1, 2, ..., K (m/s^2).
        - `harmonic_phases`: their phases (rad); a scalar is broadcast.

        **Raises:**

        `ValueError` for a non-positive `fundamental_hz` or bad arrays.
        """
        f0 = _as_1d("fundamental_hz", fundamental_hz, positive=True)
        if f0.size != 1:
            raise ValueError(f"fundamental_hz must be a single frequency in Hz, got {f0.size} values")
        f0 = float(f0[0])
        A = _as_1d("harmonic_amplitudes", harmonic_amplitudes)
        p = _as_1d("harmonic_phases", harmonic_phases)
        if p.size == 1:
            p = np.full(A.shape, p[0])
        if p.shape != A.shape:
            raise ValueError(f"harmonic_phases must have length {A.size}, got {p.size}")
        k = np.arange(1, A.size + 1, dtype=np.float64)
        self.fundamental_hz = _f64(f0)
        self.harmonic_amplitudes = _f64(A)
        self.harmonic_phases = _f64(p)
        self.peak = _f64(_periodic_peak(A, k * f0, p, 1.0 / f0))

    @classmethod
    def square(cls, accel_amplitude: float, freq_hz: float, n_harmonics: int = 7, *, sigma: bool = True):
        r"""A square-ish wave of fundamental amplitude `accel_amplitude`: odd harmonics $A\,k^{-1}$.

        $a(t) = A\sum_{k\ \mathrm{odd} \le K} \frac{\sigma_k}{k}\cos\big(k(2\pi f t) - (k-1)\pi/2\big)$,
        the Fourier series of a square wave of height $\pi A/4$, optionally with Lanczos
        factors $\sigma_k = \mathrm{sinc}(k/(K+1))$ against Gibbs overshoot.

        **Arguments:**

        - `accel_amplitude`: amplitude $A$ of the fundamental (m/s^2).
        - `freq_hz`: fundamental frequency (Hz).
        - `n_harmonics`: highest harmonic K (>= 1).
        - `sigma`: apply the Lanczos factors (default True).
        """
        check_int("n_harmonics", n_harmonics, 1)
        A = float(_as_1d("accel_amplitude", accel_amplitude)[0]) if np.ndim(accel_amplitude) == 0 else None
        if A is None:
            raise ValueError(f"accel_amplitude must be a single number in m/s^2, got shape {np.shape(accel_amplitude)}")
        if A == 0:
            raise ValueError(
                "accel_amplitude must be non-zero (m/s^2): use no excitation (base=None) for a fixed platform"
            )
        k = np.arange(1, n_harmonics + 1)
        amps = np.where(k % 2 == 1, A / k, 0.0)
        if sigma:
            amps = amps * np.sinc(k / (n_harmonics + 1))
            amps = amps / amps[0] * A
        # cos(k x - (k-1) pi/2) = (-1)^((k-1)/2) cos(k x) for odd k: the cosine series of sign(cos x)
        phases = -(k - 1) * np.pi / 2
        return cls(freq_hz, amps, phases)

    @classmethod
    def clipped_sine(cls, accel_amplitude: float, freq_hz: float, clip: float, n_harmonics: int = 9):
        r"""A cosine of amplitude `accel_amplitude` clipped symmetrically at $\pm$`clip` m/s^2.

        The clipped wave's Fourier coefficients (odd cosine harmonics) are computed
        numerically and truncated at harmonic `n_harmonics`.

        **Arguments:**

        - `accel_amplitude`: amplitude before clipping (m/s^2, > 0).
        - `freq_hz`: fundamental (Hz).
        - `clip`: clipping level (m/s^2, in (0, accel_amplitude]).
        - `n_harmonics`: highest harmonic kept (>= 1).

        **Raises:**

        `ValueError` for a clip outside (0, accel_amplitude] or bad `n_harmonics`.
        """
        check_positive("accel_amplitude", accel_amplitude, "m/s^2")
        A = float(accel_amplitude)
        c = float(as_real("clip", clip, "m/s^2"))
        if not (0 < c <= A):
            raise ValueError(f"clip must be in (0, accel_amplitude] = (0, {A}] m/s^2, got {clip!r}")
        check_int("n_harmonics", n_harmonics, 1)
        n = 4096
        x = 2 * np.pi * np.arange(n) / n
        wave = np.clip(A * np.cos(x), -c, c)
        coef = 2 * np.fft.rfft(wave)[1 : n_harmonics + 1] / n
        return cls(freq_hz, np.abs(coef), np.angle(coef))

    @property
    def max_freq_hz(self):
        """Highest harmonic frequency $K f_0$ (Hz)."""
        return self.fundamental_hz * self.harmonic_amplitudes.shape[-1]

    @property
    def rms(self):
        """RMS acceleration (m/s^2): $\\sqrt{\\sum A_k^2/2}$."""
        return jnp.sqrt(jnp.sum(self.harmonic_amplitudes**2) / 2)

    def accel(self, t):
        k = jnp.arange(1, self.harmonic_amplitudes.shape[-1] + 1)
        return _tone_sum(t, self.harmonic_amplitudes, k * self.fundamental_hz, self.harmonic_phases)

    def peak_accel(self):
        return self.peak


class RandomVibration(AbstractExcitation):
    r"""Band-limited random vibration with a given one-sided PSD, as a seeded random-phase tone sum.

    $a(t) = \sum_i A_i\cos(2\pi f_i t + \phi_i)$ with tones on the grid $f_i = i/T$
    inside the band, amplitudes $A_i = \sqrt{2 S(f_i)/T}$ (so the power in each bin of
    width $1/T$ is $S(f_i)/T$) and phases $\phi_i$ uniform in $[0, 2\pi)$ drawn from
    `seed`. The record is smooth, periodic with period $T$ (choose $T$ longer than the
    run), Gaussian to a good approximation for many tones, and reproducible. Its mean
    square over a period is exactly $\sum A_i^2/2$; when `rms` is given the amplitudes
    are scaled to give exactly that RMS (the spectrum's shape is kept).

    **Fields:**

    - `tone_freqs_hz`, `tone_amplitudes`, `tone_phases`: the tones (Hz, m/s^2, rad).
    - `period`: $T$ (s).
    - `peak`: strict bound of $|a(t)|$ over all t, computed on one period (m/s^2).
    """

    tone_freqs_hz: Float[Array, " n"]
    tone_amplitudes: Float[Array, " n"]
    tone_phases: Float[Array, " n"]
    period: Float[Array, ""]
    peak: Float[Array, ""]

    def __init__(
        self,
        psd_freqs_hz: ArrayLike,
        psd: ArrayLike,
        *,
        rms: float | None = None,
        period: float = 64.0,
        seed: int = 0,
    ):
        """**Arguments:**

        - `psd_freqs_hz`: increasing frequencies (Hz) at which the one-sided PSD is
            given; the band is `[psd_freqs_hz[0], psd_freqs_hz[-1]]`, the PSD is linear
            in between and zero outside.
        - `psd`: one-sided PSD values, (m/s^2)^2/Hz, >= 0.
        - `rms`: if given, scale to this RMS acceleration (m/s^2, > 0).
        - `period`: record period $T$ (s); the tone spacing is $1/T$ Hz.
        - `seed`: integer seed of the phases.

        **Raises:**

        `ValueError` for non-increasing frequencies, negative PSD, a band holding no
        tone or more than `MAX_TONES` (100000) tones, a non-positive `rms` or `period`.
        """
        fp = _as_1d("psd_freqs_hz", psd_freqs_hz, positive=True)
        S = _as_1d("psd", psd, nonneg=True)
        if fp.size < 2 or fp.shape != S.shape:
            raise ValueError(f"psd_freqs_hz and psd need the same length >= 2, got {fp.size} and {S.size}")
        if np.any(np.diff(fp) <= 0):
            raise ValueError("psd_freqs_hz must be strictly increasing")
        check_positive("period", period, "s")
        T = float(period)
        check_int("seed", seed)
        n_tones = (fp[-1] - fp[0]) * T
        if not n_tones <= MAX_TONES:
            raise ValueError(
                f"the band [{float(fp[0])!r}, {float(fp[-1])!r}] Hz holds about {n_tones:.3g} tones of spacing "
                f"1/period = {1 / T:.3g} Hz, more than {MAX_TONES}: shorten period or narrow the band"
            )
        i0 = int(np.ceil(fp[0] * T - 1e-9))
        i1 = int(np.floor(fp[-1] * T + 1e-9))
        f = np.arange(max(i0, 1), i1 + 1) / T
        if f.size == 0:
            raise ValueError(f"the band [{fp[0]}, {fp[-1]}] Hz holds no tone of spacing 1/period = {1 / T} Hz")
        Si = np.interp(f, fp, S)
        A = np.sqrt(2 * Si / T)
        if rms is not None:
            check_positive("rms", rms, "m/s^2")
            r = float(rms)
            total = np.sqrt(np.sum(A**2) / 2)
            if total == 0:
                raise ValueError("psd is zero over the band, cannot scale to the requested rms")
            A = A * (r / total)
        phases = np.random.default_rng(seed).uniform(0, 2 * np.pi, f.size)
        self.tone_freqs_hz = _f64(f)
        self.tone_amplitudes = _f64(A)
        self.tone_phases = _f64(phases)
        self.period = _f64(T)
        self.peak = _f64(_periodic_peak(A, f, phases, T))

    @classmethod
    def flat(cls, rms: float, f_lo: float, f_hi: float, *, period: float = 64.0, seed: int = 0):
        """Flat (white) PSD over [f_lo, f_hi] Hz with the given RMS (m/s^2)."""
        check_positive("f_lo", f_lo, "Hz")
        check_positive("f_hi", f_hi, "Hz")
        if not (float(f_hi) > float(f_lo) > 0):
            raise ValueError(f"need 0 < f_lo < f_hi (Hz), got f_lo={f_lo!r}, f_hi={f_hi!r}")
        return cls([f_lo, f_hi], [1.0, 1.0], rms=rms, period=period, seed=seed)

    @property
    def max_freq_hz(self):
        """Highest tone frequency (Hz)."""
        return jnp.max(self.tone_freqs_hz)

    @property
    def rms(self):
        """RMS acceleration over a period (m/s^2)."""
        return jnp.sqrt(jnp.sum(self.tone_amplitudes**2) / 2)

    def psd_at_tones(self):
        """One-sided PSD at the tone frequencies, $A_i^2 T/2$ ((m/s^2)^2/Hz)."""
        return self.tone_amplitudes**2 * self.period / 2

    def accel(self, t):
        return _tone_sum(t, self.tone_amplitudes, self.tone_freqs_hz, self.tone_phases)

    def peak_accel(self):
        return self.peak


class RecordedAccel(AbstractExcitation):
    r"""A measured acceleration record $a(t_j)$, interpolated by a cubic spline.

    The spline ("not-a-knot", $C^2$) is built once with scipy; `accel(t)` evaluates the
    piecewise cubic in JAX (traceable, differentiable in $t$). Outside the record
    the platform is at rest, $a = 0$, unless `periodic=True` (the record then repeats;
    it should start and end alike). The record's mean is removed when
    `remove_mean=True` (default), since a platform cannot accelerate one way forever.

    **Fields:**

    - `knots`: sample times (s), shape (n,), relative to the first sample (which is t = 0).
    - `coeffs`: spline coefficients, shape (4, n-1).
    - `periodic`: whether the record repeats (static).
    - `peak`: exact max of $|a(t)|$ of the spline (m/s^2).
    - `max_freq_hz`: frequency below which 99.9 % of the record's variance lies (Hz),
        used for the default `dtmax` (Hann-windowed spectrum, so a little above the
        true content).
    """

    knots: Float[Array, " n"]
    coeffs: Float[Array, "4 m"]
    peak: Float[Array, ""]
    max_freq_hz: Float[Array, ""]
    periodic: bool = eqx.field(static=True)

    def __init__(self, times: ArrayLike, accel: ArrayLike, *, periodic: bool = False, remove_mean: bool = True):
        """**Arguments:**

        - `times`: sample times (s), strictly increasing, at least 4 samples.
        - `accel`: accelerations (m/s^2, upward), same length.
        - `periodic`: repeat the record outside its span (default: rest outside).
        - `remove_mean`: subtract the record's time-averaged mean (default True).

        **Raises:**

        `ValueError` for non-increasing or non-finite times, mismatched lengths, fewer
        than 4 samples, non-finite accelerations.
        """
        from scipy.interpolate import CubicSpline

        check_bool("periodic", periodic)
        check_bool("remove_mean", remove_mean)
        t = _as_1d("times", times)
        a = _as_1d("accel", accel)
        if t.size != a.size:
            raise ValueError(f"times and accel must have the same length, got {t.size} and {a.size}")
        if t.size < 4:
            raise ValueError(f"a record needs at least 4 samples, got {t.size}")
        d = np.diff(t)
        if np.any(d <= 0):
            j = int(np.argmax(d <= 0))
            raise ValueError(
                f"times must be strictly increasing; times[{j}] = {float(t[j])!r} s is followed by "
                f"times[{j + 1}] = {float(t[j + 1])!r} s"
            )
        t = t - t[0]
        if remove_mean:
            a = a - np.trapezoid(a, t) / t[-1]
        if periodic:
            a = a.copy()
            a[-1] = a[0]  # a periodic spline needs equal end values
        spline = CubicSpline(t, a, bc_type="periodic" if periodic else "not-a-knot")
        ext = spline.derivative().roots(extrapolate=False)
        cand = np.concatenate([t, ext[np.isfinite(ext)]])
        peak = float(np.max(np.abs(spline(cand))))
        # Spectral content: uniform resampling and the 99.9 % variance frequency.
        n = int(min(max(4 * t.size, 1024), 2**20))
        tu = np.linspace(0, t[-1], n)
        su = spline(tu)
        spec = np.abs(np.fft.rfft((su - np.mean(su)) * np.hanning(n))) ** 2  # Hann: little leakage
        fr = np.fft.rfftfreq(n, tu[1] - tu[0])
        cum = np.cumsum(spec)
        fmax = fr[min(int(np.searchsorted(cum, 0.999 * cum[-1])) + 1, fr.size - 1)] if cum[-1] > 0 else fr[1]
        self.knots = _f64(t)
        self.coeffs = _f64(spline.c)
        self.peak = _f64(peak)
        self.max_freq_hz = _f64(max(float(fmax), float(fr[1])))
        self.periodic = bool(periodic)

    @classmethod
    def from_csv(
        cls,
        path: str | os.PathLike,
        *,
        time_column: str = "time",
        accel_column: str = "accel",
        periodic: bool = False,
        remove_mean: bool = True,
    ) -> RecordedAccel:
        """Load a record from a CSV file with a header row naming the time (s) and acceleration (m/s^2) columns.

        **Arguments:**

        - `path`: the CSV file.
        - `time_column`, `accel_column`: header names of the two columns (default
            `time`, `accel`); matched case-insensitively, ignoring spaces and a unit in
            brackets, e.g. `Time [s]`.
        - `periodic`, `remove_mean`: as in the constructor.

        **Raises:**

        `ValueError` for a missing file, missing columns (the message lists the header
        found), non-numeric cells, non-increasing times, or fewer than 4 rows.
        """
        return cls(
            *read_accel_csv(path, time_column=time_column, accel_column=accel_column),
            periodic=periodic,
            remove_mean=remove_mean,
        )

    @property
    def duration(self):
        """Span of the record (s)."""
        return self.knots[-1]

    def accel(self, t):
        x = self.knots
        t = jnp.asarray(t, jnp.float64)
        tt = jnp.mod(t, x[-1]) if self.periodic else t
        i = jnp.clip(jnp.searchsorted(x, tt, side="right") - 1, 0, x.shape[0] - 2)
        s = tt - x[i]
        c = self.coeffs[:, i]
        val = ((c[0] * s + c[1]) * s + c[2]) * s + c[3]
        if self.periodic:
            return val
        return jnp.where((t >= 0) & (t <= x[-1]), val, 0.0)

    def peak_accel(self):
        return self.peak


def _norm(name: str) -> str:
    name = name.split("[")[0].split("(")[0]
    return "".join(name.lower().split())


def read_csv_rows(path, *, example: str = "time,accel") -> list[tuple[int, list[str]]]:
    """The non-blank, non-comment rows of a CSV text file as (line number, cells); the
    first is the header. `example` is a header quoted in the errors.

    **Raises:**

    `ValueError` naming the file: missing, a folder, not UTF-8 text, not CSV, unreadable,
    or empty. `TypeError` if `path` is not a file name.
    """
    try:
        path = os.fspath(path)
    except TypeError:
        raise TypeError(f"path must be a file name (str or os.PathLike), got {type(path).__name__}") from None
    if os.path.isdir(path):
        raise ValueError(f"CSV file {path!r} is a folder, not a file")
    if not os.path.isfile(path):
        raise ValueError(f"CSV file {path!r} does not exist")
    rows = []  # (line number in the file, cells)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f)
            for r in reader:
                if r and r[0].lstrip().startswith("#"):
                    continue
                if r and any(c.strip() for c in r):
                    rows.append((reader.line_num, r))
    except UnicodeDecodeError as e:
        raise ValueError(
            f"CSV file {path!r} is not a text file (byte {e.object[e.start : e.start + 1]!r} at offset {e.start} is not "
            f"UTF-8): give a CSV text file with a header row, e.g. {example!r}"
        ) from None
    except csv.Error as e:
        raise ValueError(
            f"CSV file {path!r} cannot be read as CSV ({e}); is it a text file with a header row?"
        ) from None
    except OSError as e:
        raise ValueError(f"cannot read CSV file {path!r}: {e.strerror or e}") from None
    if not rows:
        raise ValueError(f"CSV file {path!r} is empty (no header row such as {example!r})")
    return rows


def read_accel_csv(path, *, time_column: str = "time", accel_column: str = "accel"):
    """Read (times, accelerations) from a CSV with a header row; see `RecordedAccel.from_csv`.

    The file must be UTF-8 text (a byte-order mark is allowed); lines starting with `#`
    and blank lines are skipped.

    **Returns:**

    Two float64 numpy arrays `(times_s, accel_m_s2)`.

    **Raises:**

    - `ValueError` naming the file and, where there is one, the line at fault: a
        missing file, a folder, an unreadable or binary (non-text) file, no header or no
        data rows, missing columns (the message lists the header found), a cell that is
        not a number, a non-finite value, or times that do not increase.
    - `TypeError` if `time_column` / `accel_column` are not strings.
    """
    for name, col in (("time_column", time_column), ("accel_column", accel_column)):
        if not isinstance(col, str):
            raise TypeError(f"{name} must be a column name (str), got {col!r}")
    rows = read_csv_rows(path)
    path = os.fspath(path)
    header = [_norm(h) for h in rows[0][1]]
    want = {"time": _norm(time_column), "accel": _norm(accel_column)}
    if want["time"] == want["accel"]:
        raise ValueError(f"time_column and accel_column name the same column {time_column!r}")
    idx = {}
    for key, col in want.items():
        if col not in header:
            raise ValueError(
                f"CSV file {path!r} has no column {col!r} (the {key} column); header is {rows[0][1]!r}. "
                f"Name the columns with time_column= / accel_column= (CLI: --time-column / --accel-column)."
            )
        idx[key] = header.index(col)
    if len(rows) < 2:
        raise ValueError(f"CSV file {path!r} has a header but no data rows")
    t, a = [], []
    for line, r in rows[1:]:
        try:
            tv, av = float(r[idx["time"]]), float(r[idx["accel"]])
        except (IndexError, ValueError):
            raise ValueError(f"CSV file {path!r}, line {line}: cannot read a number from {r!r}") from None
        if not (np.isfinite(tv) and np.isfinite(av)):
            raise ValueError(f"CSV file {path!r}, line {line}: values must be finite, got {r!r}")
        t.append(tv)
        a.append(av)
    t = np.asarray(t)
    a = np.asarray(a)
    d = np.diff(t)
    if np.any(d <= 0):
        j = int(np.argmax(d <= 0))
        raise ValueError(
            f"CSV file {path!r}: times must be strictly increasing; line {rows[j + 1][0]} has t = {float(t[j])!r} s "
            f"and line {rows[j + 2][0]} has t = {float(t[j + 1])!r} s"
        )
    return t, a
