r"""Amplitude spectra of simulated signals and their peaks (paper Figs. ratt1compare1/2,
hugeratt1/2).

The spectrum of a uniformly sampled signal $x_k$, $k = 0..N-1$, with window $w_k$ is the
single-sided amplitude spectrum

$$A(f_m) = \frac{2}{\sum_k w_k}\Big|\sum_k w_k (x_k - \bar x) e^{-2\pi i mk/N}\Big|,\qquad
f_m = \frac{m}{N\,\Delta t},$$

scaled so that a sinusoid of amplitude $A$ at a bin frequency shows a peak of height
$A$. The bin width is $1/(N\Delta t)$ Hz.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._checks import as_real, check_choice, check_finite, check_int, check_nonnegative

_WINDOWS = ("hann", "hamming", "blackman", "rect")


class Spectrum(eqx.Module):
    """Single-sided amplitude spectrum (result of `amplitude_spectrum`).

    **Fields:**

    - `freqs_hz`: bin frequencies in Hz, shape (n_bins,).
    - `amplitude`: amplitude per bin, in the unit of the signal, shape (..., n_bins).
    - `bin_hz`: bin width $1/(N\\Delta t)$ in Hz.
    """

    freqs_hz: Float[Array, " n_bins"]
    amplitude: Float[Array, "... n_bins"]
    bin_hz: Float[Array, ""]


def _window(name: str, n: int):
    k = jnp.arange(n)
    if name == "hann":
        return 0.5 - 0.5 * jnp.cos(2 * jnp.pi * k / n)
    if name == "hamming":
        return 0.54 - 0.46 * jnp.cos(2 * jnp.pi * k / n)
    if name == "blackman":
        return 0.42 - 0.5 * jnp.cos(2 * jnp.pi * k / n) + 0.08 * jnp.cos(4 * jnp.pi * k / n)
    return jnp.ones(n)


def amplitude_spectrum(
    ts: Float[ArrayLike, " n"],
    x: Float[ArrayLike, "... n"],
    *,
    window: str = "hann",
    pad_factor: int = 1,
) -> Spectrum:
    r"""Windowed-DFT amplitude spectrum of a uniformly sampled signal (Hz).

    The mean is removed first. Works on several signals at once (leading axes of `x`).

    **Arguments:**

    - `ts`: sample times in s, uniformly spaced, shape (n,).
    - `x`: signal(s), shape (..., n), e.g. `sol.ys[:, 1]` (pitch rate $\omega_2$, rad/s).
    - `window`: `"hann"` (default), `"hamming"`, `"blackman"` or `"rect"`.
    - `pad_factor`: zero-pad to `pad_factor * n` samples (interpolates the spectrum;
        does not improve the resolution $1/T$).

    **Returns:**

    A `Spectrum`; `bin_hz` is the spacing of `freqs_hz`.

    **Raises:**

    - `ValueError` if `ts` is not 1-D, finite, uniformly spaced and increasing with at
        least 8 samples, if `x` does not end in that many samples or (concrete `x`) is
        not finite, or for an unknown `window`.
    - `TypeError` for non-numeric `ts` or `x`, or a `pad_factor` that is not an int.
    """
    tsn = as_real("ts", ts, "s")
    if tsn is None:
        raise TypeError("ts must be concrete sample times: amplitude_spectrum reads them outside jit")
    if tsn.ndim != 1 or tsn.size < 8:
        raise ValueError(f"ts must be 1-D with at least 8 samples, got shape {tsn.shape}")
    check_finite("ts", tsn, "s")
    dt = np.diff(tsn)
    if not (np.all(dt > 0) and np.allclose(dt, dt[0], rtol=1e-6, atol=0)):
        raise ValueError("ts must be uniformly spaced and increasing (resample first)")
    check_choice("window", window, _WINDOWS)
    check_int("pad_factor", pad_factor, 1)
    as_real("x", x)
    x = jnp.asarray(x, dtype=jnp.float64)
    n = tsn.size
    if x.ndim == 0 or x.shape[-1] != n:
        raise ValueError(f"x must end in {n} samples (len(ts)), got shape {x.shape}")
    check_finite("x", x)
    w = _window(window, n)
    xw = (x - jnp.mean(x, axis=-1, keepdims=True)) * w
    nfft = pad_factor * n
    X = jnp.fft.rfft(xw, n=nfft, axis=-1)
    amp = 2.0 * jnp.abs(X) / jnp.sum(w)
    d = float(np.mean(dt))
    return Spectrum(jnp.asarray(np.fft.rfftfreq(nfft, d)), amp, jnp.asarray(1.0 / (n * d)))


class Peaks(eqx.Module):
    """Peaks of a spectrum, strongest first (result of `find_peaks`).

    **Fields:**

    - `freqs_hz`: peak frequencies in Hz, refined by a parabola through the log
        amplitudes of the three bins around each maximum.
    - `amplitude`: peak heights (bin value), unit of the signal.
    - `bins`: index of the maximal bin of each peak.
    """

    freqs_hz: np.ndarray
    amplitude: np.ndarray
    bins: np.ndarray


def find_peaks(
    spectrum: Spectrum,
    n_peaks: int = 2,
    *,
    min_rel_height: float = 1e-3,
    min_separation_hz: float | None = None,
    fmin_hz: float = 0.0,
) -> Peaks:
    """The strongest local maxima of a single amplitude spectrum.

    **Arguments:**

    - `spectrum`: a `Spectrum` of one signal (`amplitude` 1-D).
    - `n_peaks`: at most this many peaks are returned.
    - `min_rel_height`: ignore maxima below this fraction of the highest one.
    - `min_separation_hz`: peaks closer than this to a stronger one are dropped
        (default: 3 bins, the main-lobe half-width of a Hann window is 2 bins).
    - `fmin_hz`: ignore bins below this frequency (Hz), e.g. to skip a slow drift.

    **Returns:**

    A `Peaks`, strongest first (possibly fewer than `n_peaks`).

    **Raises:**

    `ValueError` for a batched spectrum or bad arguments, `TypeError` if `spectrum` is
    not a `Spectrum` or `n_peaks` not an int.
    """
    if not isinstance(spectrum, Spectrum):
        raise TypeError(f"spectrum must be a Spectrum (from amplitude_spectrum), got {type(spectrum).__name__}")
    check_int("n_peaks", n_peaks, 1)
    check_nonnegative("fmin_hz", fmin_hz, "Hz")
    if min_separation_hz is not None:
        check_nonnegative("min_separation_hz", min_separation_hz, "Hz")
    amp = np.asarray(spectrum.amplitude, dtype=np.float64)
    f = np.asarray(spectrum.freqs_hz, dtype=np.float64)
    if amp.ndim != 1:
        raise ValueError(f"find_peaks takes one spectrum (1-D amplitude), got shape {amp.shape}")
    if not (0.0 <= as_real("min_rel_height", min_rel_height) < 1.0):  # pyright: ignore[reportOperatorIssue]
        raise ValueError(f"min_rel_height must be in [0, 1), got {min_rel_height!r}")
    df = f[1] - f[0]
    sep = 3.0 * float(spectrum.bin_hz) if min_separation_hz is None else float(min_separation_hz)
    # By hand rather than `scipy.signal.find_peaks`: a bin counts as a maximum against its real
    # neighbours, also where a neighbour lies below `fmin_hz` (masking those bins would make the
    # flank of a stronger peak below the cut a peak), and only peaks at or above `fmin_hz`
    # compete for `min_separation_hz`.
    interior = np.arange(1, amp.size - 1)
    is_max = (amp[interior] > amp[interior - 1]) & (amp[interior] >= amp[interior + 1]) & (f[interior] >= fmin_hz)
    cand = interior[is_max]
    if cand.size == 0:
        return Peaks(np.zeros(0), np.zeros(0), np.zeros(0, int))
    cand = cand[amp[cand] >= min_rel_height * amp[cand].max()]
    cand = cand[np.argsort(-amp[cand])]
    chosen: list[int] = []
    for c in cand:
        # (exactly `sep` apart is not closer: a relative 1e-9 absorbs the rounding of f)
        if all(abs(f[c] - f[k]) >= sep * (1.0 - 1e-9) for k in chosen):
            chosen.append(int(c))
        if len(chosen) == n_peaks:
            break
    bins = np.array(chosen, dtype=int)
    la, lb, lc = (np.log(np.maximum(amp[bins + o], 1e-300)) for o in (-1, 0, 1))
    denom = la - 2 * lb + lc
    shift = np.where(denom < 0, 0.5 * (la - lc) / np.where(denom < 0, denom, 1.0), 0.0)
    return Peaks(f[bins] + np.clip(shift, -0.5, 0.5) * df, amp[bins], bins)


def rate_spectra(sol, *, window: str = "hann", t_min: float = 0.0, pad_factor: int = 1) -> Spectrum:
    r"""Amplitude spectra of the roll and pitch rates $(\omega_1, \omega_2)$ of a `Solution`.

    **Arguments:**

    - `sol`: a `Solution` saved at uniformly spaced times.
    - `window`, `pad_factor`: as in `amplitude_spectrum`.
    - `t_min`: drop samples before this time (s), e.g. a transient.

    **Returns:**

    A `Spectrum` with `amplitude` of shape (2, n_bins): row 0 roll rate $\omega_1$,
    row 1 pitch rate $\omega_2$ (rad/s).

    **Raises:**

    As `amplitude_spectrum`; `ValueError` also for a non-finite `t_min` or one that
    leaves fewer than 8 samples.
    """
    check_finite("t_min", t_min, "s")
    ts = np.asarray(sol.ts)
    keep = ts >= t_min
    return amplitude_spectrum(ts[keep], jnp.asarray(sol.ys)[keep][:, :2].T, window=window, pad_factor=pad_factor)
