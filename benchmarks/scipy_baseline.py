"""The baseline a user would otherwise write: scipy `solve_ivp` in a Python loop over frequencies.

The right-hand side is an independent plain-Python re-implementation of the paper's
equations (floats and `math`, the fastest scalar Python for 3-vectors; a jitted JAX
function called per evaluation is slower because of dispatch overhead). It is checked
against `rattlejax.vector_field` in `benchmarks/run.py` before any timing.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp


def make_rhs(body, accel_amplitude, freq_hz, g=9.81, drag=None):
    """Return f(t, y) for one lane, as plain Python."""
    M = float(body.mass)
    a1, a2, a3 = (float(x) ** 2 for x in np.asarray(body.semi_axes))
    I = np.asarray(body.inertia_matrix, dtype=float)
    I11, I12, I22, I33 = float(I[0, 0]), float(I[0, 1]), float(I[1, 1]), float(I[2, 2])
    h = float(body.com_offset)
    A = float(accel_amplitude)
    om = 2 * math.pi * float(freq_hz)
    if drag is not None:
        dv = [float(x) for x in np.asarray(drag.dv)]
        dw = [float(x) for x in np.asarray(drag.dw)]

    def rhs(t, y):
        w1, w2, w3, u1, u2, u3 = y
        # contact vector r = -k (a1 u1, a2 u2, a3 u3) - (0, 0, h)
        Au1, Au2, Au3 = a1 * u1, a2 * u2, a3 * u3
        k = 1.0 / math.sqrt(u1 * Au1 + u2 * Au2 + u3 * Au3)
        r1, r2, r3 = -k * Au1, -k * Au2, -k * Au3 - h
        # u' = u x w
        ud1 = u2 * w3 - u3 * w2
        ud2 = u3 * w1 - u1 * w3
        ud3 = u1 * w2 - u2 * w1
        kd = -(k**3) * (Au1 * ud1 + Au2 * ud2 + Au3 * ud3)
        rd1 = -(k * a1 * ud1 + kd * Au1)
        rd2 = -(k * a2 * ud2 + kd * Au2)
        rd3 = -(k * a3 * ud3 + kd * Au3)
        gapp = g + A * math.cos(om * t)
        # q = r' x w + (w x r) x w + gapp u
        x1 = rd2 * w3 - rd3 * w2
        x2 = rd3 * w1 - rd1 * w3
        x3 = rd1 * w2 - rd2 * w1
        c1 = w2 * r3 - w3 * r2
        c2 = w3 * r1 - w1 * r3
        c3 = w1 * r2 - w2 * r1
        q1 = x1 + (c2 * w3 - c3 * w2) + gapp * u1
        q2 = x2 + (c3 * w1 - c1 * w3) + gapp * u2
        q3 = x3 + (c1 * w2 - c2 * w1) + gapp * u3
        b1 = M * (r2 * q3 - r3 * q2)
        b2 = M * (r3 * q1 - r1 * q3)
        b3 = M * (r1 * q2 - r2 * q1)
        Iw1, Iw2, Iw3 = I11 * w1 + I12 * w2, I12 * w1 + I22 * w2, I33 * w3
        b1 += Iw2 * w3 - Iw3 * w2
        b2 += Iw3 * w1 - Iw1 * w3
        b3 += Iw1 * w2 - Iw2 * w1
        if drag is not None:
            v1 = r2 * w3 - r3 * w2
            v2 = r3 * w1 - r1 * w3
            v3 = r1 * w2 - r2 * w1
            f1, f2, f3 = -dv[0] * abs(v1) * v1, -dv[1] * abs(v2) * v2, -dv[2] * abs(v3) * v3
            b1 += -dw[0] * abs(w1) * w1 - (r2 * f3 - r3 * f2)
            b2 += -dw[1] * abs(w2) * w2 - (r3 * f1 - r1 * f3)
            b3 += -dw[2] * abs(w3) * w3 - (r1 * f2 - r2 * f1)
        rr = r1 * r1 + r2 * r2 + r3 * r3
        S11 = I11 + M * (rr - r1 * r1)
        S12 = I12 - M * r1 * r2
        S13 = -M * r1 * r3
        S22 = I22 + M * (rr - r2 * r2)
        S23 = -M * r2 * r3
        S33 = I33 + M * (rr - r3 * r3)
        A11 = S22 * S33 - S23 * S23
        A12 = S13 * S23 - S12 * S33
        A13 = S12 * S23 - S13 * S22
        A22 = S11 * S33 - S13 * S13
        A23 = S12 * S13 - S11 * S23
        A33 = S11 * S22 - S12 * S12
        det = S11 * A11 + S12 * A12 + S13 * A13
        wd1 = (A11 * b1 + A12 * b2 + A13 * b3) / det
        wd2 = (A12 * b1 + A22 * b2 + A23 * b3) / det
        wd3 = (A13 * b1 + A23 * b2 + A33 * b3) / det
        return [wd1, wd2, wd3, ud1, ud2, ud3]

    return rhs


def make_rhs_numpy(body, accel_amplitude, freq_hz, g=9.81):
    """The same RHS as a user would first write it: numpy vectors, `np.cross`, `np.linalg.solve`."""
    M = float(body.mass)
    A2 = np.asarray(body.semi_axes, dtype=float) ** 2
    I = np.asarray(body.inertia_matrix, dtype=float)
    e3h = np.array([0.0, 0.0, float(body.com_offset)])
    A = float(accel_amplitude)
    om = 2 * np.pi * float(freq_hz)

    def rhs(t, y):
        w, u = y[:3], y[3:]
        Au = A2 * u
        k = 1.0 / np.sqrt(u @ Au)
        r = -k * Au - e3h
        ud = np.cross(u, w)
        kd = -(k**3) * (Au @ ud)
        rd = -(k * A2 * ud + kd * Au)
        gapp = g + A * np.cos(om * t)
        b = M * np.cross(r, np.cross(rd, w) + np.cross(np.cross(w, r), w) + gapp * u) + np.cross(I @ w, w)
        S = I + M * ((r @ r) * np.eye(3) - np.outer(r, r))
        return np.concatenate([np.linalg.solve(S, b), ud])

    return rhs


def scipy_lane(
    body,
    freq_hz,
    *,
    method="DOP853",
    rtol=1e-8,
    atol=1e-10,
    t1=10.0,
    y0=None,
    accel_amplitude=3.0,
    dtmax_periods=0.1,
    drag=None,
    rhs_style="python",
):
    """Spin at t1, the number of RHS evaluations and the solver status for one lane.

    `dtmax_periods` caps the step at that fraction of the forcing period; `None` for no cap.
    """
    if y0 is None:
        y0 = [0.0, 0.0, 0.0, 0.02, 0.02, -math.sqrt(1 - 2 * 0.02**2)]
    if rhs_style == "numpy":
        rhs = make_rhs_numpy(body, accel_amplitude, freq_hz)
    else:
        rhs = make_rhs(body, accel_amplitude, freq_hz, drag=drag)
    max_step = np.inf if dtmax_periods is None else dtmax_periods / freq_hz
    sol = solve_ivp(rhs, (0.0, t1), np.asarray(y0, dtype=float), method=method, rtol=rtol, atol=atol, max_step=max_step)
    y = sol.y[:, -1]
    return -(y[0] * y[3] + y[1] * y[4] + y[2] * y[5]), sol.nfev, sol.status
