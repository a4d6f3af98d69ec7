"""Record the outputs that `tests/test_regression.py` pins (run once, before a refactor).

    python tests/record_regression.py            # writes tests/data/regression.json

The cases are small (short horizons, few lanes) and cover every feature that runs a
trajectory: simulate, simulate_attitude, adaptive and fixed-step sweeps (with drag, a
window and a body batch), harvested power and harvest maps, a sensor bank's response and
frequency estimate, a linear design and a design verification sweep.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np

import rattlejax as rj

OUT = pathlib.Path(__file__).parent / "data" / "regression.json"


def cases() -> dict:
    p1 = rj.PRESETS["paper-I"]
    out = {}
    sol = rj.simulate(rj.Model(p1, rj.Sinusoid(3.0, 19.0)), rj.upright_state(), 2.0, n_save=3)
    out["simulate_y1"] = np.asarray(sol.ys[-1])
    att = rj.simulate_attitude(rj.Model(p1, rj.Sinusoid(3.0, 19.0)), rj.upright_state(), 1.0, n_save=3)
    out["attitude_y1"] = np.asarray(att.ys[-1])
    out["attitude_z1"] = np.asarray(att.zs[-1])
    freqs = np.array([12.0, 19.0, 25.0])
    ds = rj.sweep(p1, freqs, t1=2.0, method="dopri8", progress=False)
    for k in ("spin", "peak_w1", "peak_w2", "min_normal_force", "num_steps"):
        out[f"sweep_adaptive_{k}"] = ds[k].values
    ds = rj.sweep(p1, freqs, t1=2.0, method="fixed-dopri8", window=(1.0, 2.0), progress=False)
    for k in ("spin", "spin_t1", "peak_w1", "min_normal_force", "num_steps"):
        out[f"sweep_fixed_{k}"] = ds[k].values
    bodies = rj.Rattleback(
        np.full(2, float(p1.mass)),
        np.tile(np.asarray(p1.semi_axes), (2, 1)),
        np.tile(np.asarray(p1.principal_inertia), (2, 1)),
        np.array([0.02, -0.02]),
        np.zeros(2),
    )
    ds = rj.sweep(bodies, freqs, t1=1.5, drag=rj.paper_drag("cgs"), window=(1.0, 1.5), method="dopri8", progress=False)
    out["sweep_batch_drag_spin"] = ds["spin"].values
    out["harvested_power"] = np.asarray(
        rj.harvested_power(p1, 19.0, accel_amplitude=3.0, load=np.array([1e-7, 1e-6]), t1=4.0, t_avg=2.0)
    )
    hd = rj.harvest_dataset(p1, [18.0, 20.0], [3.0], [1e-6], t1=3.0, t_avg=1.0)
    out["harvest_dataset_power"] = hd["power"].values
    out["harvest_dataset_residual_small"] = np.array(
        [float(np.nanmax(np.abs(hd["bookkeeping_residual"].values))) < 1e-8]
    )
    bank = rj.design_sensor_array(14.0, 28.0, 3)
    resp = rj.array_response(bank, np.array([15.0, 22.0]), accel_amplitude=3.0, t_read=[2.0])
    n = resp["spin"].values
    out["sensor_spins"] = n
    out["sensor_ok"] = ~resp["failed"].values
    est = rj.estimate_frequency(bank, np.asarray(n)[1, :, 0], threshold=0.5)
    out["sensor_estimate_hz"] = np.array([float(est.freq_hz)])
    res = rj.design_for_resonance(27.5, p1, free=("a2", "a3", "delta"), stage="linear")
    out["design_linear_params"] = np.array(
        [float(res.body.semi_axes[1]), float(res.body.semi_axes[2]), float(res.body.delta)]
    )
    v = rj.verification_sweep(p1, np.linspace(15.0, 25.0, 5), t1=2.0, rtol=1e-9, atol=1e-11)
    out["verification_spins"] = np.asarray(v.spin)
    return out


if __name__ == "__main__":
    data = {k: np.asarray(v, dtype=np.float64).tolist() for k, v in cases().items()}
    OUT.write_text(json.dumps(data, indent=1))
    print(f"wrote {OUT} ({len(data)} cases)")
