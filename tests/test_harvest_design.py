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


def _fixed_step_power(body, base, loads, load_fraction=1.0):
    """`rattlejax.harvest` on the design's fixed-step path, one lane per load (the grid's batch size)."""
    loads = np.resize(np.asarray(loads, np.float64), N_GRID)
    res = rj.harvest(
        body,
        base,
        load=loads,
        load_fraction=load_fraction,
        t1=T1,
        t_avg=T_AVG,
        method="fixed-dopri8",  # the default dtmax_periods: 0.1 / 24 Hz, as the design's
    )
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
        assert c.remeasured_gain > 1 and c.gain > 1, c.name  # the design beats both, re-measured too
    assert "stages['power']" in str(res)


@pytest.mark.slow
def test_comparisons_are_the_same_size_at_their_best_loads(two_tone):
    """paper-I: its proportions and delta at the design's a1 and mass; resonance-only: the predicted
    resonance on the dominant line. Each at the best load of the refined grid (as `optimal_load`)."""
    base, res = two_tone
    paper, reso = res.comparisons["paper-I"], res.comparisons["resonance"]
    ref = rj.PRESETS["paper-I"]
    a = np.asarray(paper.body.semi_axes)
    assert a[0] == pytest.approx(float(res.body.semi_axes[0]), rel=1e-12)
    assert a / a[0] == pytest.approx(np.asarray(ref.semi_axes) / float(ref.semi_axes[0]), rel=1e-12)
    assert float(paper.body.mass) == pytest.approx(float(res.body.mass), rel=1e-12)
    assert float(paper.body.delta) == pytest.approx(float(ref.delta), rel=1e-12)
    assert res.lines_hz[0] == pytest.approx(24.0, rel=2e-3)  # the dominant line is the 3 m/s^2 tone
    assert reso.predicted_hz == pytest.approx(res.lines_hz[0], rel=1e-6)
    assert float(rj.predicted_resonance_hz(reso.body)) == pytest.approx(reso.predicted_hz, rel=1e-9)
    for c in (paper, reso):
        p = _fixed_step_power(c.body, base, [c.load, c.load * 1.25, c.load / 1.25])
        assert p[0] == pytest.approx(c.power, rel=1e-10)
        assert c.power >= p[1:].max(), c.name


def test_paper_geometry_of_a_density_is_a_solid_of_that_density():
    """With `constraints.density` the paper-I comparison is made of the design's material (its mass
    follows its volume), without it it has the design's mass."""
    from rattlejax._design import params_from_body
    from rattlejax._harvest_design import _paper_geometry

    x = params_from_body(rj.Rattleback.solid_ellipsoid(2e-3, (60e-3, 9e-3, 8e-3), 0.1, 0.0))
    ref = rj.PRESETS["paper-I"]
    a = np.asarray(ref.semi_axes) * 60e-3 / float(ref.semi_axes[0])
    fixed_mass = _paper_geometry(x, None)
    assert float(fixed_mass.mass) == pytest.approx(2e-3, rel=1e-12)
    assert np.asarray(fixed_mass.semi_axes) == pytest.approx(a, rel=1e-12)
    solid = _paper_geometry(x, 1200.0)
    assert float(solid.mass) == pytest.approx(1200.0 * 4 / 3 * math.pi * np.prod(a), rel=1e-12)
    assert float(solid.delta) == pytest.approx(float(ref.delta))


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
def test_power_scales_with_the_load_fraction(one_tone):
    """Only the share `load_fraction` of c_e n^2 reaches the electrical load; the motion does
    not depend on it. So the design's power is `harvest`'s at that fraction, and the design
    and its re-measurement scale together (the same design as at fraction 1, to optimiser
    round-off)."""
    base, full = one_tone
    half = rj.design_harvester(base, rj.PRESETS["paper-I"], free=FREE, compare=False, load_fraction=0.5, **SETTINGS)
    assert _fixed_step_power(half.body, base, [half.load], load_fraction=0.5)[0] == pytest.approx(half.power, rel=1e-10)
    assert half.power == pytest.approx(0.5 * full.power, rel=2e-2)
    assert half.remeasured_power == pytest.approx(0.5 * full.remeasured_power, rel=2e-2)
    assert half.remeasured_power / half.power == pytest.approx(full.remeasured_power / full.power, rel=1e-2)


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
    with pytest.raises(ValueError, match=r"chunk_size must be an int >= 1, got 0"):
        rj.design_harvester(base, t1=2.0, t_avg=1.0, chunk_size=0)
    with pytest.raises(ValueError, match=r"n_starts must be an int >= 1, got 2.5"):
        rj.design_harvester(base, t1=2.0, t_avg=1.0, n_starts=2.5)
    with pytest.raises(ValueError, match=r"load_bounds must be .*got \(1e-09,\)"):
        rj.design_harvester(base, t1=2.0, t_avg=1.0, load_bounds=(1e-9,))
    with pytest.raises(ValueError, match=r"segments must be .* >= 0 s, got \[-1.0\]"):
        rj.design_harvester(base, t1=2.0, t_avg=1.0, segments=[-1.0])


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
    # design_harvester's own checks reach the command line as one error line, before any run
    assert main(["design", "--objective", "power", "--tolerances", "a1=1e-4"]) == 2
    err = capsys.readouterr().err
    assert "tolerances names 'a1', which is not free (free: a2, a3, delta)" in err and "Traceback" not in err
    assert main(["design", "--objective", "power", "--load-bounds", "1e-4,1e-6"]) == 2
    err = capsys.readouterr().err
    assert "--load-bounds must be lo,hi with 0 < lo < hi (N m s), got '1e-4,1e-6'" in err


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
    """Tolerances x segments: two starts on 2 x 2 samples are 8 lanes, run in two chunks of the
    fixtures' 4 lanes (`chunk_size=4`: the compiled program is reused); every sample's power,
    the design's and the comparisons', equals an independent `harvest` run of that sample."""
    base, _ = two_tone
    settings = {**SETTINGS, "n_starts": 2, "steps": 2}
    res = rj.design_harvester(
        base,
        rj.PRESETS["paper-I"],
        free=FREE,
        tolerances={"a2": 1e-4, "delta": 0.0087},
        n_samples=2,
        segments=[0.0, 0.1],  # 0.5 s would be the same segment: a whole number of periods of both tones
        chunk_size=4,
        **settings,
    )
    assert (res.report["n_lanes"], res.report["chunk_size"]) == (8, 4)
    rb = res.robustness
    assert rb["kind"] == "tolerances and segments" and rb["n_samples"] == len(rb["powers"]) == 4
    assert res.objective == pytest.approx(np.mean(rb["powers"]), rel=1e-12)
    assert rb["powers"][0] == res.power and rb["min"] <= res.objective <= rb["max"]
    assert len({round(p, 15) for p in rb["powers"]}) == 4  # four different samples, not one repeated

    def sample_power(body_params, sample, load):
        body = _body(body_params, **{k: body_params[k] + d for k, d in sample["dx"].items()})
        # a segment from offset t0 on is the record with its phases advanced by 2 pi f t0
        seg = rj.MultiTone(base.accel_amplitudes, base.freq_hz, 2 * np.pi * np.asarray(base.freq_hz) * sample["offset"])
        return _fixed_step_power(body, seg, [load])[0]

    params = res.report["params"]
    for sample, p in zip(rb["samples"], rb["powers"]):
        assert all(abs(d) <= tol for d, tol in zip(sample["dx"].values(), (1e-4, 0.0087)))
        assert sample_power(params, sample, res.load) == pytest.approx(p, rel=1e-8)
    assert set(rb["comparisons"]) == {"paper-I", "resonance"}
    c = res.comparisons["resonance"]
    a = np.asarray(c.body.semi_axes)
    c_params = dict(
        a1=a[0], a2=a[1], a3=a[2], delta=float(c.body.delta), h=float(c.body.com_offset), mass=float(c.body.mass)
    )
    for sample, p in zip(rb["samples"], rb["comparisons"]["resonance"]["powers"]):
        assert sample_power(c_params, sample, c.load) == pytest.approx(p, rel=1e-8)
