"""One set of stepping options for every batch entry point (`rattlejax._stepping`)."""

import inspect

import numpy as np
import pytest

import rattlejax as rj
from rattlejax._stepping import AUTO_METHODS, STEPPING_DEFAULTS, plan_stepping

ENTRY_POINTS = {
    "sweep": rj.sweep,
    "harvest": rj.harvest,
    "harvested_power": rj.harvested_power,
    "optimal_load": rj.optimal_load,
    "harvest_dataset": rj.harvest_dataset,
    "design_harvester": rj.design_harvester,
    "verification_sweep": rj.verification_sweep,
    "array_response": rj.array_response,
    "read_array": rj.read_sensor_array,
    "baseline_spins": rj.sensor_baseline_spins,
    "characterise": rj.characterise_sensor,
}


@pytest.mark.parametrize("name", sorted(ENTRY_POINTS))
def test_every_batch_entry_point_takes_the_same_stepping_options(name):
    params = inspect.signature(ENTRY_POINTS[name]).parameters
    got = {k: params[k].default for k in STEPPING_DEFAULTS if k in params}
    assert got == STEPPING_DEFAULTS, name
    for k in STEPPING_DEFAULTS:
        assert params[k].kind is inspect.Parameter.KEYWORD_ONLY, (name, k)
    assert "dtmax" not in params, name  # seconds: spelled dt_max everywhere


def test_auto_is_the_method_each_entry_point_is_built_for():
    assert plan_stepping("sweep").method == "fixed-dopri8"
    assert plan_stepping("sweep").tol == 1e-6
    assert plan_stepping("sweep", tol=1e-9).steps_per_period > plan_stepping("sweep").steps_per_period
    assert plan_stepping("harvest").method == "dopri8" and plan_stepping("harvest").adaptive
    assert plan_stepping("design_harvester").method == "fixed-dopri8"
    assert plan_stepping("sensor").method == "dopri8"
    assert set(AUTO_METHODS) == {
        "sweep",
        "harvest",
        "harvest_dataset",
        "design_harvester",
        "verification_sweep",
        "sensor",
    }


@pytest.mark.parametrize(
    "entry, options, match",
    [
        ("harvest", dict(tol=1e-6), r"tol = 1e-06: harvest has no per-lane refinement"),
        ("sensor", dict(method="fixed-dopri8"), r"method must be an adaptive method for sensor"),
        ("verification_sweep", dict(method="rk4"), r"adaptive method for verification_sweep"),
        ("design_harvester", dict(method="dopri8"), r"fixed-step method for design_harvester"),
        ("sweep", dict(method="euler"), r"method must be one of \['auto', 'dopri8'"),
        ("sweep", dict(method=3), r"method must be a string"),
        ("harvest", dict(rtol=0.0), r"rtol must be a finite scalar > 0, got 0.0"),
        ("harvest", dict(atol="1e-10"), r"atol must be a finite scalar > 0, got '1e-10'"),
        ("harvest", dict(dtmax_periods=np.inf), r"dtmax_periods must be a finite scalar > 0"),
        ("harvest", dict(dt_max=-1.0), r"dt_max must be a finite scalar > 0, got -1.0"),
        ("harvest", dict(max_steps=0), r"max_steps must be an int >= 1"),
        ("sweep", dict(tol=10.0), r"tol"),
        ("sweep", dict(steps_per_period=True), r"steps_per_period must be a finite scalar > 0"),
    ],
)
def test_one_validator_names_the_option(entry, options, match):
    with pytest.raises(ValueError, match=match):
        plan_stepping(entry, **options)


def test_entry_points_refuse_bad_stepping_before_running(paper1):
    base = rj.Sinusoid(3.0, 19.0)
    with pytest.raises(ValueError, match="tol = 1e-06: harvest"):
        rj.harvest(paper1, base, load=1e-7, t1=1.0, t_avg=0.5, tol=1e-6)
    with pytest.raises(ValueError, match="harvest_dataset has no per-lane refinement"):
        rj.harvest_dataset(paper1, [19.0], [3.0], [1e-7], t1=1.0, t_avg=0.5, tol=1e-6)
    arr = rj.sensor_array_from_bodies([paper1])
    with pytest.raises(ValueError, match="adaptive method for sensor"):
        rj.array_response(arr, [19.0], accel_amplitude=3.0, t_read=[1.0], method="rk4")
    with pytest.raises(ValueError, match="array_method='design'"):
        rj.characterise_sensor(10.0, 30.0, [3], accel_amplitudes=[1.0], t_read=[1.0], method="design")
    with pytest.raises(ValueError, match="dt_max must be"):
        rj.sweep(paper1, [19.0], t1=1.0, dt_max=0.0, progress=False)


def test_dt_max_caps_the_adaptive_step_of_sweep_and_harvest(paper1):
    """`dt_max` (s) caps the step on the adaptive path too: the step count is at least
    t1 / dt_max, and without it the same lane takes fewer steps."""
    t1, cap = 0.5, 2e-3
    free = rj.sweep(paper1, [19.0], t1=t1, method="dopri8", progress=False)
    capped = rj.sweep(paper1, [19.0], t1=t1, method="dopri8", dt_max=cap, progress=False)
    assert int(capped["num_steps"].values[0]) >= t1 / cap > int(free["num_steps"].values[0])
    np.testing.assert_allclose(capped["spin"].values, free["spin"].values, atol=1e-6)
    base = rj.Sinusoid(3.0, 19.0)
    h_free = rj.harvest(paper1, base, load=1e-7, t1=t1, t_avg=0.25)
    h_cap = rj.harvest(paper1, base, load=1e-7, t1=t1, t_avg=0.25, dt_max=cap)
    assert int(h_cap.num_steps) >= t1 / cap > int(h_free.num_steps)


def test_every_batch_result_records_its_stepping_the_same_way(paper1):
    """Sweep, harvester map and sensor bank: one set of output conventions (the stepping
    options under the same attribute names, the drag law as the same text, CF attributes,
    `status` as CF flags)."""
    drag = rj.paper_drag("cgs")
    results = {
        "sweep": rj.sweep(paper1, [15.0, 19.0], t1=0.5, drag=drag, progress=False),
        "harvest_dataset": rj.harvest_dataset(paper1, [19.0], [3.0], [1e-7], t1=0.5, t_avg=0.25, drag=drag),
        "sensor": rj.array_response(
            rj.sensor_array_from_bodies([paper1]), [19.0], accel_amplitude=3.0, t_read=[0.5], drag=drag
        ),
    }
    keys = set(STEPPING_DEFAULTS) - {"method"} | {"method", "requested_method"}
    for name, ds in results.items():
        assert keys <= set(ds.attrs), (name, keys - set(ds.attrs))
        assert ds.attrs["requested_method"] == "auto", name
        assert ds.attrs["drag"] == results["sweep"].attrs["drag"], name
        assert ds.attrs["Conventions"] == "CF-1.8" and "Nanda" in ds.attrs["references"], name
        assert "flag_meanings" in ds["status"].attrs, name
    assert results["sweep"].attrs["method"] == "fixed-dopri8"
    assert results["harvest_dataset"].attrs["method"] == results["sensor"].attrs["method"] == "dopri8"
