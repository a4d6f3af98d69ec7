"""identify_motion: body, dissipation, initial state and nuisances from a record of motion.

The records are made by an integrator that is not rattlejax's (tests/motion_reference.py:
Newton-Euler with the contact force as an unknown, scipy DOP853), with gyro noise of
0.02 rad/s and accelerometer (vertical) noise of 0.005 at 200 Hz, and the fits start
20-30 % off.
"""

import functools
import os
import sys

import numpy as np
import pytest
import xarray as xr

import rattlejax as rj

sys.path.insert(0, os.path.dirname(__file__))
import motion_reference as mr  # noqa: E402

DRAG = rj.paper_drag()
TRUTH = {
    "mass": 0.0007,
    "axes": (0.047, 0.0104, 0.0099),
    "inertia": (2.9e-8, 3.2e-7, 3.25e-7),
    "delta": 0.16,
    "com_offset": 0.001,
    "g": 9.81,
    "dv": np.asarray(DRAG.dv),
    "dw": np.asarray(DRAG.dw),
}
TRUE_VALUES = {"delta": 0.16, "I11": 2.9e-8, "com_offset": 0.001, "dw3": float(DRAG.dw[2])}
Y0 = np.array([0.0, 0.0, -5.0, 0.01, 0.01, -np.sqrt(1 - 2e-4)])  # spinning the wrong way: it reverses
RATE = 200.0
SW, SU = 0.02, 0.005
NOISE = {"w1": SW, "w2": SW, "w3": SW, "u1": SU, "u2": SU, "u3": SU}


@functools.cache
def clean_record(t1: float, accel: float = 0.0, freq: float = 0.0, drag: bool = True):
    t = np.arange(0.0, t1, 1.0 / RATE)
    p = dict(TRUTH) if drag else {k: v for k, v in TRUTH.items() if k not in ("dv", "dw")}
    if accel:
        p["accel"] = lambda s: accel * np.cos(2 * np.pi * freq * s)
    return t, mr.record(p, Y0, t)


def noisy(t, Y, seed: int, bias=(0.0, 0.0, 0.0)) -> xr.Dataset:
    rng = np.random.default_rng(seed)
    cols = {f"w{i + 1}": Y[:, i] + bias[i] + SW * rng.normal(size=t.size) for i in range(3)}
    cols.update({f"u{i + 1}": Y[:, 3 + i] + SU * rng.normal(size=t.size) for i in range(3)})
    return xr.Dataset(
        {k: ("time", v, {"units": "rad/s" if k[0] == "w" else "1"}) for k, v in cols.items()},
        coords={"time": ("time", t, {"units": "s"})},
    )


def rough_start(seed: int):
    """The body and drag 20-30 % off (a random sign per parameter)."""
    rng = np.random.default_rng(1000 + seed)

    def off():
        return 1.0 + rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 0.3)

    body = rj.Rattleback(TRUTH["mass"], TRUTH["axes"], (2.9e-8 * off(), 3.2e-7, 3.25e-7), 0.16 * off(), 0.001 * off())
    return body, rj.QuadraticDrag(DRAG.dv, np.asarray(DRAG.dw) * np.array([1.0, 1.0, off()]))


FREE = ["delta", "I11", "com_offset", "dw3", "y0"]


def fit(seed: int, t1: float = 4.0, **kw):
    t, Y = clean_record(t1)
    body, drag = rough_start(seed)
    return rj.identify_motion(noisy(t, Y, seed), body, free=FREE, noise=NOISE, drag=drag, **kw)


def test_the_reference_integrator_is_rattlejax_s_model():
    """The independent field equals rattlejax's to round-off (so a record is the model's)."""
    body = rj.Rattleback(TRUTH["mass"], TRUTH["axes"], TRUTH["inertia"], TRUTH["delta"], TRUTH["com_offset"])
    model = rj.Model(body, None, DRAG)
    rng = np.random.default_rng(0)
    for _ in range(5):
        u = np.array([0, 0, -1.0]) + 0.3 * rng.normal(size=3)
        y = np.concatenate([3 * rng.normal(size=3), u / np.linalg.norm(u)])
        a = np.asarray(rj.vector_field(0.0, y, model))
        np.testing.assert_allclose(mr.field(0.0, y, TRUTH), a, rtol=0, atol=1e-12 * np.max(np.abs(a)))


@pytest.mark.slow
def test_intervals_cover_the_truth_at_their_level():
    """20 noise seeds, each from its own rough start: every parameter's 95 % interval holds
    the truth in at least 19 of 20, and the errors over the standard errors have a mean
    square near 1 (intervals neither too narrow nor too wide: a chi-square with 80 degrees
    of freedom lies in [0.6, 1.5] with probability > 99 %)."""
    z = {k: [] for k in TRUE_VALUES}
    covered = {k: 0 for k in TRUE_VALUES}
    for seed in range(20):
        f = fit(seed)
        assert f.converged, (seed, f.message)
        assert 0.9 < f.rms_normalised < 1.1, seed
        assert f.integration_error < 0.01 and f.continuity < 0.01
        for k, v in TRUE_VALUES.items():
            lo, hi = f.intervals[k]
            covered[k] += lo <= v <= hi
            z[k].append((f.params[k] - v) / f.std[k])
    assert all(c >= 19 for c in covered.values()), covered
    msq = np.mean(np.square(np.concatenate(list(z.values()))))
    assert 0.6 < msq < 1.5, (msq, z)
    # the fitted initial state too
    np.testing.assert_allclose(f.y0, Y0, atol=5 * SW)  # pyright: ignore[reportPossiblyUnbound]


@pytest.mark.slow
def test_intervals_shrink_as_the_record_lengthens():
    short, long = fit(0, t1=2.0), fit(0, t1=4.0)
    for k in TRUE_VALUES:
        w_short = short.intervals[k][1] - short.intervals[k][0]
        w_long = long.intervals[k][1] - long.intervals[k][0]
        assert w_long < w_short, (k, w_short, w_long)
    # the drag acts over the whole record: its interval shrinks the most
    dw3 = [f.intervals["dw3"][1] - f.intervals["dw3"][0] for f in (short, long)]
    assert dw3[1] < 0.5 * dw3[0], dw3


@pytest.mark.slow
def test_a_parameter_the_record_cannot_pin_down_is_reported():
    """Without dissipation, scaling the mass and the three moments together leaves the
    motion unchanged (only I / M enters), and a timing offset means nothing on a resting
    platform: both are said, with infinite intervals, instead of confident numbers; the
    ratios stay pinned down."""
    t, Y = clean_record(2.0, drag=False)
    body = rj.Rattleback(TRUTH["mass"] * 1.2, TRUTH["axes"], np.array(TRUTH["inertia"]) * 1.2, 0.16, 0.001)
    f = rj.identify_motion(noisy(t, Y, 0), body, free=["mass", "inertia", "time_offset", "y0"], noise=NOISE)
    assert f.converged and 0.9 < f.rms_normalised < 1.1
    assert ("time_offset",) in f.unidentifiable
    scale = next(g for g in f.unidentifiable if "mass" in g)
    assert set(scale) == {"mass", "I11", "I22", "I33"}, f.unidentifiable
    for k in ("mass", "I11", "I22", "I33", "time_offset"):
        assert f.intervals[k][1] == np.inf, (k, f.intervals[k])
    for i, k in enumerate(("I11", "I22", "I33")):  # I / M is what the record determines
        np.testing.assert_allclose(f.params[k] / f.params["mass"], TRUTH["inertia"][i] / TRUTH["mass"], rtol=0.02)
    text = str(f)
    assert "not identifiable" in text and "platform rests" in text and "only their ratios" in text
