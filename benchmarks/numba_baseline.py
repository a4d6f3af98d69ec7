"""The speed anchor: the same sweep as a compiled numba loop, the way a performance-minded
user would write it without rattlejax.

- `rhs`: the paper's vector field for the conservative model on a sinusoidal base, hand
  flattened to scalar float arithmetic (an independent re-derivation of
  `rattlejax.vector_field`; `check_rhs` compares the two on random states and bodies).
- `spin_kernel`: `@njit(parallel=True)`, `prange` over lanes; each lane integrates from its
  initial state with scipy's 12-stage DOP853 tableau (`scipy.integrate.DOP853.A/B/C`) at
  fixed steps and returns the spin $n = -\\omega\\cdot\\hat u$ at `t1`. The tableau is
  written into the kernel's source as literals (zero coefficients skipped), as one would by
  hand.
- `lane_params`, `lane_steps`: per-lane inputs from a `rattlejax.Rattleback` and base
  frequencies; steps `n = ceil(t1 * spp * max(f, f_body))`, with `f_body` the body's
  fastest rest mode (Hz) and `spp` the steps per period, `dt = t1 / n`.

Run `python benchmarks/numba_baseline.py` for the RHS check and one timed sweep.
Needs the `bench` extra (`pip install -e ".[bench]"`).
"""

from __future__ import annotations

import math
import os
import time

import numba
import numpy as np
from numba import njit, prange
from scipy.integrate import DOP853

#: Per-lane parameter vector layout (`lane_params`).
PARAMS = ("mass", "a1sq", "a2sq", "a3sq", "I11", "I12", "I22", "I33", "h", "g", "A", "omega", "phase")
N_STAGES = DOP853.n_stages  # 12


@njit(inline="always", cache=False)
def rhs(t, w1, w2, w3, u1, u2, u3, p):
    """dy/dt of one state (w, u) for the parameter vector `p` (layout `PARAMS`)."""
    M, a1, a2, a3 = p[0], p[1], p[2], p[3]
    I11, I12, I22, I33, h = p[4], p[5], p[6], p[7], p[8]
    g, A, om, ph = p[9], p[10], p[11], p[12]
    # contact vector r = -k (a1 u1, a2 u2, a3 u3) - (0, 0, h), k = (u . a u)^(-1/2)
    Au1, Au2, Au3 = a1 * u1, a2 * u2, a3 * u3
    k = 1.0 / math.sqrt(u1 * Au1 + u2 * Au2 + u3 * Au3)
    r1, r2, r3 = -k * Au1, -k * Au2, -k * Au3 - h
    # u' = u x w
    ud1 = u2 * w3 - u3 * w2
    ud2 = u3 * w1 - u1 * w3
    ud3 = u1 * w2 - u2 * w1
    kd = -(k * k * k) * (Au1 * ud1 + Au2 * ud2 + Au3 * ud3)
    rd1 = -(k * a1 * ud1 + kd * Au1)
    rd2 = -(k * a2 * ud2 + kd * Au2)
    rd3 = -(k * a3 * ud3 + kd * Au3)
    gapp = g + A * math.cos(om * t + ph)
    # q = r' x w + (w x r) x w + g_app u;  b = M r x q + (I w) x w
    x1 = rd2 * w3 - rd3 * w2
    x2 = rd3 * w1 - rd1 * w3
    x3 = rd1 * w2 - rd2 * w1
    c1 = w2 * r3 - w3 * r2
    c2 = w3 * r1 - w1 * r3
    c3 = w1 * r2 - w2 * r1
    q1 = x1 + (c2 * w3 - c3 * w2) + gapp * u1
    q2 = x2 + (c3 * w1 - c1 * w3) + gapp * u2
    q3 = x3 + (c1 * w2 - c2 * w1) + gapp * u3
    Iw1, Iw2, Iw3 = I11 * w1 + I12 * w2, I12 * w1 + I22 * w2, I33 * w3
    b1 = M * (r2 * q3 - r3 * q2) + (Iw2 * w3 - Iw3 * w2)
    b2 = M * (r3 * q1 - r1 * q3) + (Iw3 * w1 - Iw1 * w3)
    b3 = M * (r1 * q2 - r2 * q1) + (Iw1 * w2 - Iw2 * w1)
    # S = I + M (|r|^2 E - r r^T), solved by its adjugate
    rr = r1 * r1 + r2 * r2 + r3 * r3
    S11 = I11 + M * (rr - r1 * r1)
    S12 = I12 - M * r1 * r2
    S13 = -M * r1 * r3
    S22 = I22 + M * (rr - r2 * r2)
    S23 = -M * r2 * r3
    S33 = I33 + M * (rr - r3 * r3)
    C11 = S22 * S33 - S23 * S23
    C12 = S13 * S23 - S12 * S33
    C13 = S12 * S23 - S13 * S22
    C22 = S11 * S33 - S13 * S13
    C23 = S12 * S13 - S11 * S23
    C33 = S11 * S22 - S12 * S12
    inv = 1.0 / (S11 * C11 + S12 * C12 + S13 * C13)
    wd1 = (C11 * b1 + C12 * b2 + C13 * b3) * inv
    wd2 = (C12 * b1 + C22 * b2 + C23 * b3) * inv
    wd3 = (C13 * b1 + C23 * b2 + C33 * b3) * inv
    return wd1, wd2, wd3, ud1, ud2, ud3


def _kernel_source() -> str:
    """Source of the lane loop with the DOP853 tableau written in as literals."""
    A, B, C = DOP853.A, DOP853.B, DOP853.C
    comp = ("w1", "w2", "w3", "u1", "u2", "u3")
    lines = [
        "def spin_kernel(P, Y0, n_steps, t1):",
        "    L = P.shape[0]",
        "    out = np.empty(L)",
        "    for i in prange(L):",
        "        p = P[i]",
        "        " + ", ".join(comp) + " = Y0[i, 0], Y0[i, 1], Y0[i, 2], Y0[i, 3], Y0[i, 4], Y0[i, 5]",
        "        n = n_steps[i]",
        "        dt = t1 / n",
        "        for s in range(n):",
        "            t = s * dt",
    ]
    for st in range(N_STAGES):
        terms = [(m, float(A[st, m])) for m in range(st) if A[st, m] != 0.0]
        args = []
        for c in comp:
            if terms:
                inc = " + ".join(f"{a!r} * k{m}_{c}" for m, a in terms)
                args.append(f"{c} + dt * ({inc})")
            else:
                args.append(c)
        ks = ", ".join(f"k{st}_{c}" for c in comp)
        lines.append(f"            {ks} = rhs(t + {float(C[st])!r} * dt, {', '.join(args)}, p)")
    for c in comp:
        inc = " + ".join(f"{float(B[m])!r} * k{m}_{c}" for m in range(N_STAGES) if B[m] != 0.0)
        lines.append(f"            {c} = {c} + dt * ({inc})")
    lines.append("        out[i] = -(w1 * u1 + w2 * u2 + w3 * u3)")
    lines.append("    return out")
    return "\n".join(lines) + "\n"


def _build_kernel():
    ns = {"np": np, "prange": prange, "rhs": rhs}
    exec(compile(_kernel_source(), "<numba_baseline.spin_kernel>", "exec"), ns)
    return njit(parallel=True, cache=False)(ns["spin_kernel"])


spin_kernel = _build_kernel()


def lane_params(body, freqs_hz, accel_amplitude=3.0, g=9.81, phase=0.0) -> np.ndarray:
    """Per-lane parameter vectors (layout `PARAMS`), shape (lanes, 13), for one body (or a
    batch with one leading axis matching `freqs_hz`) and base frequencies in Hz."""
    f = np.asarray(freqs_hz, np.float64)
    L = f.size

    def leaf(x, tail=()):
        return np.broadcast_to(np.asarray(x, np.float64), (L,) + tail)

    a = leaf(body.semi_axes, (3,))
    I = leaf(body.inertia_matrix, (3, 3))
    cols = [
        leaf(body.mass),
        a[:, 0] ** 2,
        a[:, 1] ** 2,
        a[:, 2] ** 2,
        I[:, 0, 0],
        I[:, 0, 1],
        I[:, 1, 1],
        I[:, 2, 2],
        leaf(body.com_offset),
        leaf(g),
        leaf(accel_amplitude),
        2 * np.pi * f,
        leaf(phase),
    ]
    return np.ascontiguousarray(np.stack(cols, axis=-1))


def fastest_mode_hz(body, g=9.81) -> float:
    """Fastest small-oscillation frequency (Hz) of one body at upright rest."""
    import rattlejax as rj

    return float(np.max(np.abs(np.asarray(rj.rest_eigenvalues(body, g)))) / (2 * np.pi))


def lane_steps(freqs_hz, body_hz, t1, steps_per_period) -> np.ndarray:
    """Fixed step count per lane: `ceil(t1 * spp * max(f, f_body))`."""
    f = np.maximum(np.asarray(freqs_hz, np.float64), body_hz)
    return np.ceil(t1 * steps_per_period * f - 1e-9).astype(np.int64)


def sweep_spin(body, freqs_hz, *, steps_per_period, t1=10.0, y0=None, accel_amplitude=3.0, g=9.81):
    """Spin at `t1` (rad/s) per frequency, and the step counts used."""
    import rattlejax as rj

    f = np.asarray(freqs_hz, np.float64)
    y0 = np.asarray(rj.upright_state() if y0 is None else y0, np.float64)
    Y0 = np.ascontiguousarray(np.broadcast_to(y0, (f.size, 6)))
    n = lane_steps(f, fastest_mode_hz(body, g), t1, steps_per_period)
    return spin_kernel(lane_params(body, f, accel_amplitude, g), Y0, n, float(t1)), n


def check_rhs(n_cases=200, seed=0):
    """Largest relative difference between `rhs` and `rattlejax.vector_field` over random
    bodies, states, times, frequencies and amplitudes (relative to the largest component)."""
    import jax
    import jax.numpy as jnp

    import rattlejax as rj

    rng = np.random.default_rng(seed)
    vf = jax.jit(rj.vector_field)
    worst = 0.0
    for _ in range(n_cases):
        a1 = rng.uniform(0.02, 0.08)
        a2 = rng.uniform(0.3, 0.6) * a1
        a3 = rng.uniform(0.6, 0.95) * a2
        body = rj.Rattleback(
            rng.uniform(1e-4, 1e-1),
            [a1, a2, a3],
            rng.uniform(1e-7, 1e-4, 3),
            rng.uniform(-0.6, 0.6),
            rng.uniform(-0.3, 0.3) * a3,
        )
        A, f, ph, g = rng.uniform(0, 9), rng.uniform(0.5, 40), rng.uniform(-3, 3), rng.uniform(5, 15)
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        w = rng.normal(size=3) * rng.uniform(0.1, 50)
        t = rng.uniform(0, 10)
        y = np.concatenate([w, u])
        model = rj.Model(body, rj.Sinusoid(A, f, ph), g=g)
        want = np.asarray(vf(jnp.asarray(t), jnp.asarray(y), model))
        p = lane_params(body, [f], A, g, ph)[0]
        got = np.array(rhs(t, *y, p))
        worst = max(worst, float(np.max(np.abs(got - want)) / np.max(np.abs(want))))
    return worst


def _main():
    import rattlejax as rj

    print(f"numba {numba.__version__}, {numba.get_num_threads()} threads, {os.cpu_count()} cores")
    print(f"rhs vs rattlejax.vector_field: max relative difference {check_rhs():.2e}")
    body = rj.PRESETS["paper-I"]
    f = np.linspace(0.5, 38.0, 1024)
    t = time.perf_counter()
    sweep_spin(body, f[:2], steps_per_period=8, t1=0.01)
    print(f"compile {time.perf_counter() - t:.1f} s")
    for spp in (5, 8, 12):
        t = time.perf_counter()
        spin, n = sweep_spin(body, f, steps_per_period=spp)
        el = time.perf_counter() - t
        ns_eval = el * numba.get_num_threads() / (N_STAGES * n.sum()) * 1e9
        print(f"spp {spp:2d}: {f.size / el:7.0f} lanes/s, {ns_eval:5.0f} ns per RHS evaluation per thread")


if __name__ == "__main__":
    _main()
