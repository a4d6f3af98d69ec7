"""design_harvester: the harvester geometry and load that maximise power on a vibration record.

Both designs share one static configuration (free a2, a3, delta of paper-I, two-tone
`MultiTone` records, the same horizon, starts and grid), so the compiled design program,
the load grid and the re-measurement are built once for the module. That compile (a few
minutes on two loaded cores) makes the design tests `slow`.
"""

import dataclasses
import math
import warnings

import numpy as np
import pytest

import rattlejax as rj

T1, T_AVG = 3.0, 1.5
N_GRID = 11
SETTINGS = dict(t1=T1, t_avg=T_AVG, n_starts=4, steps=8, n_grid=N_GRID, remeasure=dict(t1=6.0))
FREE = ("a2", "a3", "delta")


@pytest.fixture(scope="module")
def two_tone():
    """1 m/s^2 at 18 Hz, near the given body's spin peak, and 3 m/s^2 at 24 Hz."""
    base = rj.MultiTone([1.0, 3.0], [18.0, 24.0])
    return base, rj.design_harvester(base, rj.PRESETS["paper-I"], free=FREE, **SETTINGS)


@pytest.fixture(scope="module")
def one_tone():
    """A 19 Hz, 3 m/s^2 sine written as a two-tone record whose second tone is silent (the
    same program as `two_tone`): `optimal_load` applies to it."""
    base = rj.MultiTone([3.0, 0.0], [19.0, 24.0])
    return base, rj.design_harvester(base, rj.PRESETS["paper-I"], free=FREE, compare=False, **SETTINGS)


def _fixed_step_power(body, base, loads):
    """`rattlejax.harvest` on the design's fixed-step path, one lane per load (the grid's batch size)."""
    loads = np.resize(np.asarray(loads, np.float64), N_GRID)
    res = rj.harvest(body, base, load=loads, t1=T1, t_avg=T_AVG, method="fixed-dopri8", dtmax=0.1 / 24.0)
    return np.asarray(res.power)


def _body(params, **change):
    p = {**params, **change}
    return rj.Rattleback.solid_ellipsoid(p["mass"], (p["a1"], p["a2"], p["a3"]), p["delta"], p["h"])


@pytest.mark.slow
def test_resonance_moves_to_the_line_with_more_power(two_tone):
    base, res = two_tone
    # Which line harvests more: the resonance design of each line (its simulated peak on the
    # line, predicted resonance line / 0.9), each at its best load of a grid.
    best = {}
    for f in (18.0, 24.0):
        body = rj.design_for_resonance(f / 0.9, rj.PRESETS["paper-I"], free=FREE).body
        best[f] = np.nanmax(_fixed_step_power(body, base, np.geomspace(1e-9, 1e-4, N_GRID)))
    strong, weak = (24.0, 18.0) if best[24.0] > best[18.0] else (18.0, 24.0)
    start = rj.PRESETS["paper-I"]
    pred0 = float(rj.predicted_resonance_hz(start))

    def nearer(pred, f, other):
        return abs(math.log(0.9 * pred / f)) < abs(math.log(0.9 * pred / other))

    assert nearer(pred0, weak, strong)  # the given body resonates at the other line ...
    assert nearer(res.predicted_hz, strong, weak)  # ... the design at the one with more power
    assert res.power > best[strong] > 10 * res.starts[0]["start_power"]
    assert res.stages["power"].power == res.power >= res.stages["spectrum"].power


@pytest.mark.slow
def test_body_is_buildable_final_stage_and_its_power_is_harvests(two_tone):
    base, res = two_tone
    assert list(res.stages) == ["spectrum", "power"]
    assert res.body is res.stages["power"].body and res.stage == "power"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an unstable upright rest would warn
        rj.check_body(res.body)
    assert res.report["violated_constraints"] == []
    rho = np.asarray(res.body.radii_of_curvature)
    assert np.all(rho >= (1 + rj.DesignConstraints().stability_margin) * float(res.body.com_height) * (1 - 1e-9))
    # the size is kept: a1 and the mass are not free
    start = rj.PRESETS["paper-I"]
    assert float(res.body.semi_axes[0]) == pytest.approx(float(start.semi_axes[0]), rel=1e-12)
    assert float(res.body.mass) == pytest.approx(float(start.mass), rel=1e-12)
    lo, hi = res.report["load_bounds"]
    assert lo < res.load < hi
    # .power is what rattlejax.harvest returns for that body and load on the same fixed-step path
    assert _fixed_step_power(res.body, base, [res.load])[0] == pytest.approx(res.power, rel=1e-10)
    assert res.window == (T1 - T_AVG, T1)
    assert res.remeasured.window == (2.0, 6.0) and "dopri8" in res.remeasured.method
    assert res.remeasured_power > 0.5 * res.power  # the power holds over a longer horizon
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.load = 1.0
    assert not res.histories.flags.writeable
    # the comparisons are on the same record, re-measured the same way
    assert set(res.comparisons) == {"paper-I", "resonance"}
    for c in res.comparisons.values():
        assert c.remeasured.window == res.remeasured.window
        assert c.remeasured_gain == pytest.approx(res.remeasured_power / c.remeasured_power)
    assert "stages['power']" in str(res)


@pytest.mark.slow
def test_gradient_matches_central_difference(two_tone):
    base, res = two_tone
    params = res.report["params"]
    for name in FREE:
        h = 1e-6 * abs(params[name])
        pp = _fixed_step_power(_body(params, **{name: params[name] + h}), base, [res.load])[0]
        pm = _fixed_step_power(_body(params, **{name: params[name] - h}), base, [res.load])[0]
        assert res.gradient[name] == pytest.approx((pp - pm) / (2 * h), rel=1e-4), name
    h = 1e-5 * res.load
    pp, pm = _fixed_step_power(res.body, base, [res.load + h, res.load - h])[:2]
    assert res.gradient["load"] == pytest.approx((pp - pm) / (2 * h), rel=1e-4, abs=1e-4 * res.power / res.load)


@pytest.mark.slow
def test_co_optimised_load_is_optimal_load(one_tone):
    base, res = one_tone
    opt = rj.optimal_load(res.body, 19.0, accel_amplitude=3.0, t1=T1, t_avg=T_AVG, bounds=res.report["load_bounds"])
    # optimal_load's resolution: the neighbours of its best load on its refined grid
    k = int(np.searchsorted(opt.loads, opt.load))
    assert opt.loads[max(k - 1, 0)] <= res.load <= opt.loads[min(k + 1, opt.loads.size - 1)]
    p_design = float(rj.harvested_power(res.body, 19.0, accel_amplitude=3.0, load=res.load, t1=T1, t_avg=T_AVG))
    assert p_design >= opt.power * (1 - 1e-3)


def test_bad_input_is_refused_before_compiling():
    base = rj.MultiTone([1.0, 3.0], [18.0, 24.0])
    with pytest.raises(ValueError, match="fixed-step method"):
        rj.design_harvester(base, t1=2.0, t_avg=1.0, method="dopri8")
    with pytest.raises(ValueError, match="t_avg"):
        rj.design_harvester(base, t1=2.0, t_avg=3.0)
    with pytest.raises(ValueError, match="not free"):
        rj.design_harvester(base, t1=2.0, t_avg=1.0, tolerances={"a1": 1e-4})
    with pytest.raises(ValueError, match="load_bounds"):
        rj.design_harvester(base, t1=2.0, t_avg=1.0, load_bounds=(1e-4, 1e-6))
    with pytest.raises(ValueError, match="below g"):
        rj.design_harvester(rj.Sinusoid(12.0, 19.0), t1=2.0, t_avg=1.0)
    rec = rj.RecordedAccel(np.linspace(0, 2, 201), np.sin(2 * np.pi * 19 * np.linspace(0, 2, 201)))
    with pytest.raises(ValueError, match="past the end of the record"):
        rj.design_harvester(rec, t1=3.0, t_avg=1.0)


def test_cli_refuses_bad_power_arguments(tmp_path, capsys):
    from rattlejax.cli import main

    assert main(["design", "--objective", "power", "--target-hz", "20"]) == 2
    assert "--target-hz does not apply" in capsys.readouterr().err
    assert main(["design", "--objective", "power", "--t-avg", "5", "--t1", "4"]) == 2
    assert "--t-avg must be <= --t1" in capsys.readouterr().err
    assert main(["design", "--objective", "power", "--tolerances", "a2"]) == 2
    assert "NAME=HALF_WIDTH" in capsys.readouterr().err
    assert main(["harvest", "--vibration", str(tmp_path / "rec.csv")]) == 2
    assert "--vibration needs --load" in capsys.readouterr().err


@pytest.mark.slow
def test_cli_design_power_writes_what_harvest_reads(two_tone, tmp_path, monkeypatch, capsys):
    """`rattlejax design --objective power --vibration rec.csv --out h.json` passes the record and the
    options to `design_harvester` and writes its result; `rattlejax harvest --body h.json --vibration
    rec.csv` reports the power at the designed load."""
    import json

    from rattlejax.cli import main

    base, res = two_tone
    ts = np.arange(0.0, 3.0 + 1e-9, 1 / 500)
    csv = tmp_path / "rec.csv"
    csv.write_text("time,accel\n" + "".join(f"{t:.4f},{float(base.accel(t)):.6f}\n" for t in ts))
    seen = {}

    def fake(base, init, **kw):
        seen.update(kw, base=base, init=init)
        return res

    monkeypatch.setattr(rj, "design_harvester", fake)
    out = tmp_path / "h.json"
    argv = [
        "design",
        "--objective",
        "power",
        "--vibration",
        str(csv),
        "--periodic",
        "--t1",
        "3",
        "--t-avg",
        "1.5",
        "--tolerances",
        "a2=1e-4,delta=0.0087",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    assert isinstance(seen["base"], rj.RecordedAccel) and seen["base"].periodic
    assert seen["free"] == FREE and seen["load"] is None and (seen["t1"], seen["t_avg"]) == (3.0, 1.5)
    assert seen["tolerances"] == {"a2": 1e-4, "delta": 0.0087}
    d = json.loads(out.read_text())
    assert (d["objective"], d["load"], d["power"]) == ("power", res.load, res.power)
    assert d["remeasured"]["power"] == res.remeasured_power and set(d["comparisons"]) == set(res.comparisons)
    assert np.allclose(rj.load_body(out).semi_axes, res.body.semi_axes, rtol=1e-15)
    monkeypatch.undo()
    capsys.readouterr()
    assert (
        main(["harvest", "--body", str(out), "--vibration", str(csv), "--periodic", "--t1", "3", "--t-avg", "1.5"]) == 0
    )
    text = capsys.readouterr().out
    rec = rj.RecordedAccel.from_csv(csv, periodic=True)
    p = float(rj.harvest(res.body, rec, load=[res.load], t1=3.0, t_avg=1.5).power[0])
    assert f"{res.load:12.4g} {p * 1e6:10.4g}" in text and "window [1.5, 3] s" in text


@pytest.mark.slow
def test_robust_design_averages_its_samples_and_reports_the_spread(two_tone):
    """Tolerances x segments: one start on 2 x 2 samples is the fixtures' lane count (no new compile)."""
    base, _ = two_tone
    settings = {**SETTINGS, "n_starts": 1, "steps": 2}
    res = rj.design_harvester(
        base,
        rj.PRESETS["paper-I"],
        free=FREE,
        tolerances={"a2": 1e-4, "delta": 0.0087},
        n_samples=2,
        segments=[0.0, 0.5],
        **settings,
    )
    rb = res.robustness
    assert rb["kind"] == "tolerances and segments" and rb["n_samples"] == len(rb["powers"]) == 4
    assert res.objective == pytest.approx(np.mean(rb["powers"]), rel=1e-12)
    assert rb["powers"][0] == res.power and rb["min"] <= res.objective <= rb["max"]
    params = res.report["params"]
    for sample, p in zip(rb["samples"], rb["powers"]):
        assert all(abs(d) <= tol for d, tol in zip(sample["dx"].values(), (1e-4, 0.0087)))
        body = _body(params, **{k: params[k] + d for k, d in sample["dx"].items()})
        # a segment from offset t0 on is the record with its phases advanced by 2 pi f t0
        seg = rj.MultiTone(base.accel_amplitudes, base.freq_hz, 2 * np.pi * np.asarray(base.freq_hz) * sample["offset"])
        assert _fixed_step_power(body, seg, [res.load])[0] == pytest.approx(p, rel=1e-8)
    assert set(rb["comparisons"]) == {"paper-I", "resonance"}
