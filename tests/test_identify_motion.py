"""identify_motion: body, dissipation, initial state and nuisances from a record of motion.

The records are made by an integrator that is not rattlejax's (tests/motion_reference.py:
Newton-Euler with the contact force as an unknown, scipy DOP853), with gyro noise of
0.02 rad/s and accelerometer (vertical) noise of 0.005 at 200 Hz, and the fits start
20-30 % off.
"""

import functools
import json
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


@functools.cache
def fit(seed: int, t1: float = 2.0):
    """The fit of seed `seed` on a record of `t1` s (kept: tests share fits and programs)."""
    t, Y = clean_record(t1)
    body, drag = rough_start(seed)
    return rj.identify_motion(noisy(t, Y, seed), body, free=FREE, noise=NOISE, drag=drag)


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
    """20 noise seeds on 2 s records, each from its own rough start: every parameter's 95 % interval holds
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
    short, long = fit(0, t1=2.0), fit(0, t1=4.0)  # the 2 s fit is the coverage test's seed 0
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


@pytest.mark.slow
def test_a_vibrating_platform_gives_the_gyro_bias_and_the_timing_offset():
    """On a shaken platform the record's clock matters: a gyro bias and the offset between
    the record's clock and the platform's are recovered with the body."""
    accel, freq, tau, bias = 3.0, 18.0, 0.004, (0.03, -0.02, 0.01)
    t = np.arange(0.0, 2.0, 1.0 / RATE)
    p = dict(TRUTH, accel=lambda s: accel * np.cos(2 * np.pi * freq * (s + tau)))
    rec = noisy(t, mr.record(p, Y0, t), 3, bias=bias)
    body, drag = rough_start(3)
    f = rj.identify_motion(
        rec,
        body,
        free=["delta", "I11", "com_offset", "gyro_bias", "time_offset", "y0"],
        noise=NOISE,
        drag=DRAG,
        base=rj.Sinusoid(accel, freq),
    )
    assert f.converged and 0.9 < f.rms_normalised < 1.1
    truth = {"delta": 0.16, "I11": 2.9e-8, "com_offset": 0.001, "time_offset": tau}
    truth.update({f"gyro_bias_w{i + 1}": b for i, b in enumerate(bias)})
    for k, v in truth.items():
        lo, hi = f.intervals[k]
        assert lo <= v <= hi, (k, v, lo, hi)
    assert f.intervals["time_offset"][1] - f.intervals["time_offset"][0] < 1e-3  # pinned to a fraction of a ms
    assert not f.unidentifiable


def _record(t, cols, units=None):
    units = units or {k: ("rad/s" if k[0] in "ws" else "1") for k in cols}
    return xr.Dataset(
        {k: ("time", np.asarray(v, float), {"units": units[k]}) for k, v in cols.items()},
        coords={"time": ("time", np.asarray(t, float), {"units": "s"})},
    )


def test_records_round_trip_through_csv_and_netcdf_in_si(tmp_path):
    t = np.arange(20) * 0.005
    w = np.sin(t)
    ds = _record(t, {"w1": w, "w2": 2 * w, "w3": 3 * w, "spin": -w})
    for ext in ("csv", "nc"):
        path = tmp_path / f"r.{ext}"
        rj.write_motion_record(ds, path)
        back = rj.read_motion_record(path)
        np.testing.assert_allclose(back["w2"].values, 2 * w, rtol=1e-9)
        np.testing.assert_allclose(back["time"].values, t, rtol=1e-9)
        assert back["w1"].attrs["units"] == "rad/s"
    (tmp_path / "deg.csv").write_text(
        "# a gyro log in degrees per second and ms\ntime [ms],w3 [deg/s]\n"
        + "".join(f"{1000 * a},{b}\n" for a, b in zip(t, np.degrees(w)))
    )
    back = rj.read_motion_record(tmp_path / "deg.csv")
    np.testing.assert_allclose(back["w3"].values, w, rtol=1e-9)
    np.testing.assert_allclose(back["time"].values, t, rtol=1e-9)


@pytest.mark.parametrize(
    "body, match",
    [
        ("time [s],w1\n", r"'w1' has no unit"),
        ("time [s],w1 [m/s]\n", r"'w1' is in 'm/s'.*rad/s"),
        ("time,w1 [rad/s]\n", r"'time' has no unit"),
        ("t [s],x [1]\n", r"no motion column"),
        ("w1 [rad/s]\n", r"no time column"),
    ],
)
def test_a_csv_header_without_names_or_units_is_refused(tmp_path, body, match):
    rows = "".join(f"{0.01 * i},{i}\n" for i in range(10))
    path = tmp_path / "r.csv"
    path.write_text(body + rows)
    with pytest.raises(ValueError, match=match):
        rj.read_motion_record(path)


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda t, w: (t[::-1].copy(), w), r"not sorted.*row 1"),
        (lambda t, w: (np.r_[t[:3], t[2], t[4:]], w), r"time 0\.01 s is repeated \(row 3 and row 4\)"),
        (lambda t, w: (t, np.r_[w[:5], np.nan, w[6:]]), r"w1 is nan at row 6 \(t = 0\.025 s\).*drop the rows"),
        (lambda t, w: (t[:5], w[:5]), r"at least 8 samples, got 5"),
    ],
)
def test_a_record_that_cannot_be_fitted_is_refused_with_where(change, match):
    t, w = change(np.arange(12) * 0.005, np.ones(12))
    with pytest.raises(ValueError, match=match):
        rj.read_motion_record(_record(t, {"w1": w}))


def test_bad_arguments_are_refused_before_any_integration():
    t = np.arange(12) * 0.005
    rec = _record(t, {"w1": np.zeros(12), "w2": np.zeros(12), "w3": np.zeros(12)})
    body = rj.PRESETS["paper-I"]
    noise = {"w1": 0.02, "w2": 0.02, "w3": 0.02}
    cases = [
        (dict(free=["delta", "a9"]), ValueError, r"free names 'a9'.*choose from"),
        (dict(free=["delta"], noise={"w1": 0.02}), ValueError, r"noise lacks the standard deviation of \['w2', 'w3'\]"),
        (dict(free=["delta"], noise={**noise, "u1": 0.01}), ValueError, r"noise names \['u1'\].*does not hold"),
        (dict(free=["delta"], noise={**noise, "w2": -1.0}), ValueError, r"noise\['w2'\]"),
        (dict(free=["delta"]), ValueError, r"y0 is needed"),
        (dict(free=["delta", "y0_w1"]), ValueError, r"free 'y0' for all of it"),
        (dict(free=["dw3", "y0"]), ValueError, r"free names 'dw3'"),  # no drag given
        (dict(free=["delta", "y0"], base=rj.Sinusoid(12.0, 18.0)), ValueError, r"below g = 9.81"),
        (dict(free=["delta", "I11", "I22", "I33", "com_offset", "a1", "a2", "a3", "y0"]), ValueError, r"too short"),
    ]
    for kw, exc, match in cases:
        kw = {"noise": noise, **kw}
        with pytest.raises(exc, match=match):
            rj.identify_motion(rec, body, **kw)
    with pytest.raises(TypeError, match="init must be a rattlejax Rattleback"):
        rj.identify_motion(rec, "paper-I", free=["delta"], noise=noise)


@pytest.mark.slow
def test_cli_identifies_a_recorded_body_and_writes_one_the_other_commands_read(tmp_path, capsys):
    """`rattlejax identify --motion`: the record as CSV, the rough start as a body file; the
    body it writes loads with --body, the fit's intervals hold the truth, a plot is drawn.
    (Its program is the one test_intervals_shrink_as_the_record_lengthens compiled.)"""
    from rattlejax.cli import main

    t, Y = clean_record(2.0)
    csv = tmp_path / "record.csv"
    rj.write_motion_record(noisy(t, Y, 0), csv)
    start, _ = rough_start(0)
    rj.save_body(start, tmp_path / "start.json")
    out, png = tmp_path / "body.json", tmp_path / "fit.png"
    argv = ["identify", "--motion", str(csv), "--noise", "w=0.02,u=0.005", "--free", "delta,I11,com_offset,dw3,y0"]
    argv += ["--body", str(tmp_path / "start.json"), "--drag", "cgs", "--out", str(out), "--plot", str(png)]
    assert main(argv + ["--quiet"]) == 0
    text = capsys.readouterr().out
    assert "95 %" in text and "wrote" in text
    d = json.loads(out.read_text())
    for k, v in TRUE_VALUES.items():
        lo, hi = d["interval_95"][k]
        assert lo <= v <= hi, (k, lo, hi)
    body = rj.load_body(out)
    np.testing.assert_allclose(float(body.delta), d["parameters"]["delta"])
    assert png.stat().st_size > 10_000
    # bad input: a clear one-line error before any fit
    assert main(["identify", "--motion", str(csv), "--free", "delta"]) == 2
    assert "--noise is required" in capsys.readouterr().err


@pytest.mark.slow
def test_a_gyro_alone_is_enough():
    """Without the accelerometer (w1..w3 only) the segment states start from a chained
    simulation of the start for u; the body is still recovered within its intervals."""
    t, Y = clean_record(2.0)
    rec = noisy(t, Y, 0)[["w1", "w2", "w3"]]
    body, _ = rough_start(0)
    f = rj.identify_motion(rec, body, free=["delta", "I11", "com_offset", "y0"], noise={k: SW for k in rec}, drag=DRAG)
    assert f.converged and 0.9 < f.rms_normalised < 1.1
    for k in ("delta", "I11", "com_offset"):
        lo, hi = f.intervals[k]
        assert lo <= TRUE_VALUES[k] <= hi, (k, lo, hi)
