"""An integrator that is not rattlejax's, for synthetic motion records.

Newton-Euler in body axes with the contact force as an unknown: six linear equations
for (w', F) per evaluation, solved with numpy, integrated with scipy's DOP853. Nothing
is imported from rattlejax: the body is given by plain numbers.

  M (v' + w x v) = F - M g_app u + f_d,   v = -w x r = r x w  (rolling),
  I w' + w x I w = r x F + tau_d,
  u' = u x w,   r(u) = -A u / sqrt(u.A u) - h e3,  A = diag(a^2),

with v' = r' x w + r x w' and r' = (dr/du) u'. The drag is the paper's quadratic one,
f_d = -dv |v| v, tau_d = -dw |w| w, componentwise.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp


def _skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def inertia_matrix(I, delta):
    c, s = np.cos(delta), np.sin(delta)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # principal axis 1 at (cos d, sin d, 0)
    return R @ np.diag(I) @ R.T


def field(t, y, p):
    w, u = y[:3], y[3:]
    M, a, h, g = p["mass"], np.asarray(p["axes"]), p["com_offset"], p["g"]
    Ib = inertia_matrix(np.asarray(p["inertia"]), p["delta"])
    A = np.diag(a**2)
    s = np.sqrt(u @ A @ u)
    r = -A @ u / s - np.array([0.0, 0.0, h])
    drdu = -A / s + np.outer(A @ u, A @ u) / s**3
    udot = np.cross(u, w)
    rdot = drdu @ udot
    v = np.cross(r, w)
    g_app = g + (p["accel"](t) if p.get("accel") else 0.0)
    dv, dw = np.asarray(p.get("dv", np.zeros(3))), np.asarray(p.get("dw", np.zeros(3)))
    fd = -dv * np.abs(v) * v
    td = -dw * np.abs(w) * w
    # unknowns x = (w', F):  I w' - r x F = tau_d - w x I w;  M r x w' - F = -M r'xw - M w x v - M g_app u + f_d
    Z = np.zeros((6, 6))
    Z[:3, :3] = Ib
    Z[:3, 3:] = -_skew(r)
    Z[3:, :3] = M * _skew(r)
    Z[3:, 3:] = -np.eye(3)
    rhs = np.concatenate([td - np.cross(w, Ib @ w), -M * np.cross(rdot, w) - M * np.cross(w, v) - M * g_app * u + fd])
    x = np.linalg.solve(Z, rhs)
    return np.concatenate([x[:3], udot])


def record(p, y0, times, rtol=1e-11, atol=1e-13):
    """States at `times` (N, 6) from `y0` at times[0]."""
    sol = solve_ivp(field, (times[0], times[-1]), y0, method="DOP853", t_eval=times, rtol=rtol, atol=atol, args=(p,))
    assert sol.success, sol.message
    return sol.y.T
