"""Applications of the rattleback: harvested power, a sensor bank, random vibration.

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


def plot_map(ds, path, var="power"):
    """Heat map of `var` (W, shown in uW) over the two swept dims of a `harvest_dataset`."""
    da = ds[var].squeeze(drop=True) * 1e6
    fig, ax = plt.subplots(figsize=(6, 4))
    y, x = da.dims[1], da.dims[0]
    m = ax.pcolormesh(ds[x], ds[y], da.transpose(y, x), shading="nearest")
    if y == "load":
        ax.set_yscale("log")
    ax.set_xlabel(f"{x} ({ds[x].attrs.get('units', '')})")
    ax.set_ylabel(f"{y} ({ds[y].attrs.get('units', '')})")
    fig.colorbar(m, ax=ax, label="mean power (uW)")
    ax.set_title(f"harvested power, window [{ds.attrs['t1_s'] - ds.attrs['t_avg_s']:g}, {ds.attrs['t1_s']:g}] s")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


ap = argparse.ArgumentParser()
ap.add_argument("--quick", action="store_true")
ap.add_argument("--out", default="docs/figures")
ap.add_argument(
    "--only", choices=("harvest", "sensor", "random"), help="run one section; results go to app_<section>.json"
)
args = ap.parse_args()
SECTIONS = (args.only,) if args.only else ("harvest", "sensor", "random")
Q = args.quick
body = rj.PRESETS["paper-I"]
t1, tavg = (6.0, 4.0) if Q else (40.0, 30.0)
res = {"t1_s": t1, "t_avg_s": tavg}
T0 = time.time()

if "harvest" in SECTIONS:
    # 1. optimal load at 19 and 20 Hz, 3 m/s^2
    fig, ax = plt.subplots(figsize=(6, 4))
    for f in (19.0, 20.0):
        opt = rj.optimal_load(
            body, f, accel_amplitude=3.0, t1=t1, t_avg=tavg, bounds=(1e-9, 1e-4), n_grid=5 if Q else 9, n_refine=1
        )
        res[f"opt_{f:g}Hz"] = {"load_Nms": opt.load, "power_uW": opt.power * 1e6}
        ax.semilogx(
            opt.loads, opt.powers * 1e6, "o-", label=f"{f:g} Hz: best {opt.power * 1e6:.3g} uW at {opt.load:.2g} N m s"
        )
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
    ds2 = rj.harvest_dataset(
        body, fr, np.array([1.0, 2.0, 3.0, 4.0, 5.0])[: 2 if Q else 5], [res["opt_20Hz"]["load_Nms"]], t1=t1, t_avg=tavg
    )
    plot_map(ds2, f"{args.out}/app_power_freq_amp.png")
    res["map_max_uW"] = float(ds.power.max()) * 1e6
    res["map_failed"] = int(ds.failed.sum() + ds2.failed.sum())
    res["amp_map_uW_at_20Hz"] = {
        f"{a:g}": float(ds2.power.sel(freq=20.0, method="nearest").sel(accel_amplitude=a).item()) * 1e6
        for a in ds2.accel_amplitude.values
    }
    print(f"[{time.time() - T0:.0f}s] maps done; max {res['map_max_uW']:.3g} uW")

    # 2b. with the paper's (cgs) drag: efficiency below 1
    hd = rj.harvest(
        body, rj.Sinusoid(3.0, 19.0), load=res["opt_19Hz"]["load_Nms"], t1=t1, t_avg=tavg, drag=rj.paper_drag("cgs")
    )
    res["with_cgs_drag_19Hz"] = {
        "power_uW": float(hd.power) * 1e6,
        "efficiency": float(hd.efficiency),
        "bookkeeping_residual_J": float(hd.bookkeeping_residual),
        "work_injected_J": float(hd.work_injected),
    }


# 3. sensor: error and smallest detected amplitude vs K, amplitude and read-out time
def sensor_section(res):
    f_lo, f_hi = 12.0, 30.0
    bias = rj.calibrate_bias(
        rj.design_sensor_array(f_lo, f_hi, 3), accel_amplitude=3.0, t_read=5.0, n_scan=7 if Q else 25
    )
    res["sensor_bias"] = bias
    Ks = [3, 5] if Q else [3, 5, 9]
    amps = [1.0, 3.0] if Q else [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0]
    trs = [2.0, 5.0] if Q else [2.0, 5.0, 10.0]
    nt = 4 if Q else 8
    ch = rj.characterise_sensor(f_lo, f_hi, Ks, accel_amplitudes=amps, t_read=trs, n_test=nt)
    chb = rj.characterise_sensor(f_lo, f_hi, Ks, accel_amplitudes=[3.0], t_read=[5.0], n_test=nt, bias=bias)
    res["sensor"] = {
        "K": Ks,
        "spacing": ch.spacing.values.tolist(),
        "accel_amplitudes": amps,
        "t_read": trs,
        "test_freq_hz": ch.test_freq_hz.values.tolist(),
        "detection": ch.attrs["detection"],
        "threshold_rad_s": ch.attrs["threshold_rad_s"],
    }
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for A in (1.0, 2.0, 3.0) if not Q else (1.0, 3.0):
        for T in trs:
            e = ch.rel_error.sel(accel_amplitude=A, t_read=T)
            med = e.median("test_freq_hz", skipna=False).values
            ax.loglog(Ks, med, "o-", label=f"A={A:g} m/s^2, t={T:g} s")
    for A in amps:
        for T in trs:
            e = ch.rel_error.sel(accel_amplitude=A, t_read=T)
            res["sensor"][f"A{A:g}_t{T:g}"] = {
                "median_rel_error": e.median("test_freq_hz", skipna=False).values.tolist(),
                "max_rel_error": e.max("test_freq_hz", skipna=False).values.tolist(),
                "detected_fraction": ch.detected.sel(accel_amplitude=A, t_read=T).mean("test_freq_hz").values.tolist(),
            }
    res["sensor"]["band_min_detected_accel"] = {
        f"t{T:g}": ch.band_min_detected_accel.sel(t_read=T).values.tolist() for T in trs
    }
    res["sensor"]["min_detected_accel_median"] = {
        f"t{T:g}": ch.min_detected_accel.sel(t_read=T).median("test_freq_hz").values.tolist() for T in trs
    }
    res["sensor"]["min_detected_accel_per_freq_t5"] = ch.min_detected_accel.sel(t_read=trs[1]).values.tolist()
    res["sensor"]["baseline_max_spin"] = ch.baseline_max_spin.values.tolist()
    eb = chb.rel_error.isel(accel_amplitude=0, t_read=0)
    res["sensor"]["A3_t5_calibrated"] = {
        "median_rel_error": eb.median("test_freq_hz").values.tolist(),
        "max_rel_error": eb.max("test_freq_hz").values.tolist(),
    }
    ax.loglog(Ks, eb.median("test_freq_hz"), "k^--", label=f"A=3, t=5 s, bias {bias:.3f} calibrated")
    ax.loglog(Ks, ch.spacing.values, "k:", label="resonance spacing")
    ax.set_xlabel("rattlebacks in the bank K (band 12-30 Hz)")
    ax.set_ylabel("median |error| / f (missing: not all detected)")
    ax.legend(fontsize=6)
    for T in trs:
        ax2.plot(Ks, ch.band_min_detected_accel.sel(t_read=T), "o-", label=f"whole band, t={T:g} s")
        ax2.plot(Ks, ch.min_detected_accel.sel(t_read=T).min("test_freq_hz"), "x:", label=f"best test freq, t={T:g} s")
    ax2.set_xlabel("K")
    ax2.set_ylabel("smallest detected amplitude (m/s^2)")
    ax2.set_title("|n - n0| > 1 rad/s, paper's initial tilt", fontsize=9)
    ax2.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(f"{args.out}/app_sensor_error.png", dpi=120)
    print(f"[{time.time() - T0:.0f}s] sensor characterised")
    # the same K = 5 bank from a nearly exact rest (tilt 1e-3 rad): no finite-amplitude spin-up between resonances
    cht = rj.characterise_sensor(
        f_lo, f_hi, [5], accel_amplitudes=[1.0, 3.0] if Q else [1.0, 3.0, 4.0], t_read=trs, n_test=nt, tilt=(1e-3, 1e-3)
    )
    res["sensor"]["tilt_1e-3_K5"] = {
        "detected_fraction": cht.detected.isel(K=0).mean("test_freq_hz").values.tolist(),
        "baseline_max_spin": cht.baseline_max_spin.isel(K=0).values.tolist(),
    }
    # 5 bodies of paper-I's mass and height by design_for_resonance (a1, a2, delta free) instead of scaling
    chd = rj.characterise_sensor(
        f_lo, f_hi, [5], accel_amplitudes=[3.0], t_read=[5.0], n_test=nt, array_method="design"
    )
    ed = chd.rel_error.isel(K=0, accel_amplitude=0, t_read=0)
    arrd = rj.design_sensor_array(f_lo, f_hi, 5, method="design")
    res["sensor"]["design_K5_A3_t5"] = {
        "median_rel_error": float(ed.median()),
        "max_rel_error": float(ed.max()),
        "detected_fraction": float(chd.detected.mean()),
        "a1_mm": (np.asarray(arrd.bodies.semi_axes[:, 0]) * 1e3).tolist(),
        "a2_mm": (np.asarray(arrd.bodies.semi_axes[:, 1]) * 1e3).tolist(),
        "delta": np.asarray(arrd.bodies.delta).tolist(),
        "resonances_hz": np.asarray(arrd.resonances_hz).tolist(),
    }
    print(f"[{time.time() - T0:.0f}s] sensor variants done")


if "sensor" in SECTIONS:
    sensor_section(res)

if "random" in SECTIONS:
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
    ax.errorbar(
        fc,
        rnd_n.mean(1),
        rnd_n.std(1),
        fmt="^-",
        capsize=3,
        label=f"random, flat +-1 Hz, same RMS ({len(seeds)} seeds)",
    )
    ax.axvline(float(rj.predicted_resonance_hz(body)), color="k", ls=":", label="predicted resonance")
    ax.set_xlabel("base (centre) frequency (Hz)")
    ax.set_ylabel("mean |spin| over [5, 10] s (rad/s)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(f"{args.out}/app_random_vs_sine.png", dpi=120)
    res["random_vs_sine"] = {
        "fc": fc.tolist(),
        "sine": sin_n,
        "square": sq_n,
        "random_mean": rnd_n.mean(1).tolist(),
        "random_std": rnd_n.std(1).tolist(),
    }
res["elapsed_s"] = time.time() - T0
print(json.dumps(res, indent=1))
with open(f"{args.out}/app_{args.only}.json" if args.only else f"{args.out}/app_results.json", "w") as f:
    json.dump(res, f, indent=1)
