"""Applications of the rattleback (issue 6): harvested power, a sensor bank, random vibration.

Writes docs/figures/app_*.png and prints the numbers quoted in docs/applications.md.
Run: `.venv/bin/python scripts/app_applications.py` (a few minutes on 2 CPU cores);
`--quick` for a smoke run.
"""

import argparse
import json
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import rattlejax as rj
from rattlejax._cli_harvest import plot_map

ap = argparse.ArgumentParser()
ap.add_argument("--quick", action="store_true")
ap.add_argument("--out", default="docs/figures")
args = ap.parse_args()
Q = args.quick
body = rj.PRESETS["paper-I"]
t1, tavg = (6.0, 4.0) if Q else (40.0, 30.0)
res = {"t1_s": t1, "t_avg_s": tavg}
T0 = time.time()

# 1. optimal load at 19 and 20 Hz, 3 m/s^2
fig, ax = plt.subplots(figsize=(6, 4))
for f in (19.0, 20.0):
    opt = rj.optimal_load(body, f, accel_amplitude=3.0, t1=t1, t_avg=tavg, bounds=(1e-9, 1e-4),
                          n_grid=5 if Q else 9, n_refine=1)
    res[f"opt_{f:g}Hz"] = {"load_Nms": opt.load, "power_uW": opt.power * 1e6}
    ax.semilogx(opt.loads, opt.powers * 1e6, "o-", label=f"{f:g} Hz: best {opt.power * 1e6:.3g} uW at {opt.load:.2g} N m s")
    print(f"[{time.time() - T0:.0f}s] optimal load at {f} Hz: {opt.load:.3g} N m s, {opt.power * 1e6:.3g} uW")
ax.set_xlabel("load c_e (N m s)")
ax.set_ylabel(f"mean power over [{t1 - tavg:g}, {t1:g}] s (uW)")
ax.set_title("paper-I harvester, base 3 m/s^2 (conservative body)")
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(f"{args.out}/app_power_vs_load.png", dpi=120)

# 2. frequency x load and frequency x amplitude maps
fr = np.linspace(17, 23, 3 if Q else 7)
ds = rj.harvest_dataset(body, fr, [3.0], np.geomspace(1e-8, 1e-5, 3 if Q else 6), t1=t1, t_avg=tavg)
plot_map(ds, f"{args.out}/app_power_freq_load.png")
ds2 = rj.harvest_dataset(body, fr, np.array([1.0, 2.0, 3.0, 4.0, 5.0])[: 2 if Q else 5], [res["opt_20Hz"]["load_Nms"]],
                         t1=t1, t_avg=tavg)
plot_map(ds2, f"{args.out}/app_power_freq_amp.png")
res["map_max_uW"] = float(ds.power.max()) * 1e6
res["map_failed"] = int((~ds.ok).sum() + (~ds2.ok).sum())
res["amp_map_uW_at_20Hz"] = {f"{a:g}": float(ds2.power.sel(freq_hz=20.0, method="nearest").sel(accel_amplitude=a).item()) * 1e6
                            for a in ds2.accel_amplitude.values}
print(f"[{time.time() - T0:.0f}s] maps done; max {res['map_max_uW']:.3g} uW")

# 2b. with the paper's (cgs) drag: efficiency below 1
hd = rj.harvest(body, rj.Sinusoid(3.0, 19.0), load=res["opt_19Hz"]["load_Nms"], t1=t1, t_avg=tavg, drag=rj.paper_drag("cgs"))
res["with_cgs_drag_19Hz"] = {"power_uW": float(hd.power) * 1e6, "efficiency": float(hd.efficiency),
                             "bookkeeping_residual_J": float(hd.bookkeeping_residual), "work_injected_J": float(hd.work_injected)}

# 3. sensor: error vs K, amplitude, read-out time
f_lo, f_hi = 12.0, 30.0
bias = rj.calibrate_bias(rj.design_sensor_array(f_lo, f_hi, 3), accel_amplitude=3.0, t_read=5.0, n_scan=7 if Q else 25)
res["sensor_bias"] = bias
Ks = [3, 5] if Q else [3, 5, 9]
ch = rj.characterise_sensor(f_lo, f_hi, Ks, accel_amplitudes=[1.0, 3.0], t_read=[2.0, 5.0, 10.0], n_test=4 if Q else 8)
chb = rj.characterise_sensor(f_lo, f_hi, Ks, accel_amplitudes=[3.0], t_read=[5.0], n_test=4 if Q else 8, bias=bias)
res["sensor"] = {}
fig, ax = plt.subplots(figsize=(6, 4))
for A in ch.accel_amplitude.values:
    for T in ch.t_read.values:
        e = ch.rel_error.sel(accel_amplitude=A, t_read=T)
        med = e.median("test_freq_hz").values
        ax.loglog(Ks, med, "o-", label=f"A={A:g} m/s^2, t={T:g} s")
        res["sensor"][f"A{A:g}_t{T:g}"] = {"median_rel_error": med.tolist(), "max_rel_error": e.max("test_freq_hz").values.tolist(),
                                         "detected": ch.detected.sel(accel_amplitude=A, t_read=T).mean("test_freq_hz").values.tolist()}
eb = chb.rel_error.isel(accel_amplitude=0, t_read=0)
res["sensor"]["A3_t5_calibrated"] = {"median_rel_error": eb.median("test_freq_hz").values.tolist(),
                                     "max_rel_error": eb.max("test_freq_hz").values.tolist()}
ax.loglog(Ks, eb.median("test_freq_hz"), "k^--", label=f"A=3, t=5 s, bias {bias:.3f} calibrated")
ax.loglog(Ks, ch.spacing.values, "k:", label="resonance spacing")
ax.set_xlabel("rattlebacks in the bank K (band 12-30 Hz)")
ax.set_ylabel("median |error| / f")
ax.legend(fontsize=7)
fig.tight_layout()
fig.savefig(f"{args.out}/app_sensor_error.png", dpi=120)
res["sensor"]["K"] = Ks
res["sensor"]["spacing"] = ch.spacing.values.tolist()
print(f"[{time.time() - T0:.0f}s] sensor characterised")

# 4. smallest detectable amplitude (K = 5 bank, 19.5 Hz, |n| > 1 rad/s)
arr = rj.design_sensor_array(f_lo, f_hi, 5)
amps = np.geomspace(0.03, 3.0, 4 if Q else 8)
tr = np.array([2.0, 5.0, 10.0])
smallest = {}
for T_i, T in enumerate(tr):
    smallest[f"{T:g}"] = None
for A in amps:
    n, ok = rj.array_response(arr, [19.5], accel_amplitude=A, t_read=tr)
    for T_i, T in enumerate(tr):
        if smallest[f"{T:g}"] is None and np.nanmax(np.abs(n[0, :, T_i])) > 1.0:
            smallest[f"{T:g}"] = float(A)
res["smallest_detectable_amp"] = smallest
print(f"[{time.time() - T0:.0f}s] smallest detectable amplitude {smallest}")

# 5. random vs sinusoid of the same RMS
rms = 3.0 / np.sqrt(2)
fc = np.linspace(14, 26, 4 if Q else 9)
seeds = [0, 1] if Q else [0, 1, 2]
T = 10.0
sin_n, rnd_n, sq_n = [], [], []
for f in fc:
    s = rj.simulate(rj.Model(body, rj.Sinusoid(3.0, f)), rj.upright_state(), T, n_save=101, rtol=1e-8, atol=1e-10)
    sin_n.append(float(np.mean(np.abs(s.spin[50:]))))
    sq = rj.PeriodicWave.square(1.0, f, 7)
    sq = rj.PeriodicWave(f, sq.harmonic_amplitudes * rms / float(sq.rms), sq.harmonic_phases)
    s = rj.simulate(rj.Model(body, sq), rj.upright_state(), T, n_save=101, rtol=1e-8, atol=1e-10)
    sq_n.append(float(np.mean(np.abs(s.spin[50:]))))
    row = []
    for sd in seeds:
        rv = rj.RandomVibration.flat(rms, f - 1.0, f + 1.0, period=64.0, seed=sd)
        s = rj.simulate(rj.Model(body, rv), rj.upright_state(), T, n_save=101, rtol=1e-8, atol=1e-10)
        row.append(float(np.mean(np.abs(s.spin[50:]))))
    rnd_n.append(row)
rnd_n = np.array(rnd_n)
fig, ax = plt.subplots(figsize=(6, 4))
ax.plot(fc, sin_n, "o-", label=f"sinusoid, amplitude 3 (RMS {rms:.2f}) m/s^2")
ax.plot(fc, sq_n, "s-", label="square-ish (7 harmonics), same RMS")
ax.errorbar(fc, rnd_n.mean(1), rnd_n.std(1), fmt="^-", capsize=3, label=f"random, flat +-1 Hz, same RMS ({len(seeds)} seeds)")
ax.axvline(float(rj.predicted_resonance_hz(body)), color="k", ls=":", label="predicted resonance")
ax.set_xlabel("base (centre) frequency (Hz)")
ax.set_ylabel("mean |spin| over [5, 10] s (rad/s)")
ax.legend(fontsize=7)
fig.tight_layout()
fig.savefig(f"{args.out}/app_random_vs_sine.png", dpi=120)
res["random_vs_sine"] = {"fc": fc.tolist(), "sine": sin_n, "square": sq_n, "random_mean": rnd_n.mean(1).tolist(),
                         "random_std": rnd_n.std(1).tolist()}
res["elapsed_s"] = time.time() - T0
print(json.dumps(res, indent=1))
with open(f"{args.out}/app_results.json", "w") as f:
    json.dump(res, f, indent=1)
