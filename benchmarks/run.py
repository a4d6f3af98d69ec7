"""rattlejax benchmarks (`make bench`): the accuracy/throughput frontier of the paper-I sweep.

One run measures, on this machine and in this process:

- every rattlejax sweep method (`rattlejax.sweep(..., method=m)`): the adaptive `dopri8`
  at a few tolerances, the fixed-step `fixed-dopri8`, `fixed-tsit5` and `rk4` at a few
  steps per period, and the sweep with no options at all (what a user gets by default);
- the numba anchor (`numba_baseline.py`: compiled loop over lanes on all cores, scipy's
  DOP853 tableau at fixed steps) at several steps per period, timed before and after the
  rattlejax runs (the best of both kept, so that a change of machine load does not favour
  either side);
- scipy's `solve_ivp(method="DOP853")` with a scalar-Python right-hand side on a few lanes.

Task: paper-I, base 3 m/s^2 at 0.5-38 Hz, conservative, spin at t1 = 10 s from the paper's
initial state. Throughput is lanes/s over `--lanes` frequencies, compilation excluded (a
first call on the same shapes; its extra time is reported as compile time). Accuracy is the
max |spin error| at t1 over 16 of those lanes spread over the band, against the adaptive
Dopri8 at rtol 1e-12, atol 1e-14. The frontier table gives, per accuracy band, the fastest
configuration of each tool whose error is at or below the band; the rattlejax and numba
configurations it picks are then re-timed alternately, so that their ratio is measured under
the same machine load.

Writes `results.md` and `results.json` (into `--out`, default this folder) and prints the
Markdown. Nothing here is asserted by tests (`tests/test_benchmarks.py` only smoke-tests a
`--quick` run).

Usage: `python benchmarks/run.py [--lanes 1024] [--quick] [--repeat 2] [--methods dopri8,rk4]
[--host-devices N] [--out DIR]`.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import time
from importlib import metadata

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
if HERE not in sys.path:
    sys.path.insert(0, HERE)

BANDS = (1e-4, 1e-6, 1e-8)
N_ERR_LANES = 16
F_LO, F_HI = 0.5, 38.0
AMPLITUDE = 3.0
#: Bodies the frontier can be measured on: a preset, and one that is not (its resonance near
#: 18.5 Hz; at 3 m/s^2 some lanes near it are sensitive, and are left out of the error).
BODIES = {
    "paper-I": ("preset", "paper-I"),
    "ellipsoid-B": ("solid_ellipsoid", (0.02, (0.04, 0.015, 0.01), 0.3, -0.002)),
}
#: An error lane counts only where the rtol 1e-12 and 1e-13 references agree to this (rad/s).
CONVERGED = 1e-10

#: rattlejax configurations per method: (label, sweep keyword arguments).
RJ_CONFIGS = {
    "dopri8": [(f"rtol {r:.0e}", dict(rtol=r, atol=r * 1e-2)) for r in (1e-6, 1e-8, 1e-10)],
    "fixed-dopri8": [(f"spp {s}", dict(steps_per_period=s)) for s in (5, 6, 7, 8, 9, 10, 12, 14, 16)],
    "fixed-tsit5": [(f"spp {s}", dict(steps_per_period=s)) for s in (8, 16, 32)],
    "rk4": [(f"spp {s}", dict(steps_per_period=s)) for s in (20, 40, 80)],
    # not in the default set (`--methods` adds them)
    "tsit5": [(f"rtol {r:.0e}", dict(rtol=r, atol=r * 1e-2)) for r in (1e-6, 1e-8)],
    "dopri5": [(f"rtol {r:.0e}", dict(rtol=r, atol=r * 1e-2)) for r in (1e-6, 1e-8)],
    "fixed-dopri5": [(f"spp {s}", dict(steps_per_period=s)) for s in (16, 32)],
}
DEFAULT_METHODS = ("dopri8", "fixed-dopri8", "fixed-tsit5", "rk4")
NUMBA_SPP = (5, 6, 7, 8, 9, 10, 12, 14, 16)
SCIPY_RTOLS = (1e-6, 1e-8, 1e-10)


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--lanes", type=int, default=None, help="frequencies in the timed sweeps (default 1024)")
    p.add_argument(
        "--quick",
        action="store_true",
        help="smoke run: 8 lanes, t1 = 0.5 s, one configuration per method (numbers meaningless)",
    )
    p.add_argument("--t1", type=float, default=None, help="horizon and read-out time in s (default 10)")
    p.add_argument("--repeat", type=int, default=None, help="timed runs per configuration, best kept (default 2)")
    p.add_argument(
        "--methods",
        default=None,
        help=f"comma-separated rattlejax methods (default {','.join(DEFAULT_METHODS)}; known: {','.join(RJ_CONFIGS)})",
    )
    p.add_argument(
        "--scipy-lanes",
        type=int,
        default=None,
        help=f"lanes for the scipy loop, taken from the {N_ERR_LANES} error lanes (default all)",
    )
    p.add_argument("--no-numba", action="store_true", help="skip the numba anchor")
    p.add_argument("--no-scipy", action="store_true", help="skip the scipy loop")
    p.add_argument(
        "--host-devices",
        type=int,
        default=None,
        help="split the CPU into N XLA host devices (sets XLA_FLAGS before jax starts)",
    )
    p.add_argument(
        "--body",
        default="paper-I",
        choices=sorted(BODIES),
        help="the swept body (default paper-I; 'ellipsoid-B' is not a preset: "
        "Rattleback.solid_ellipsoid(0.02, (0.04, 0.015, 0.01), 0.3, -0.002))",
    )
    p.add_argument("--out", default=HERE, help="folder for results.md and results.json (default benchmarks/)")
    a = p.parse_args(argv)
    a.lanes = a.lanes or (8 if a.quick else 1024)
    a.t1 = a.t1 or (0.5 if a.quick else 10.0)
    a.repeat = a.repeat or (1 if a.quick else 2)
    a.methods = tuple(a.methods.split(",")) if a.methods else DEFAULT_METHODS
    unknown = [m for m in a.methods if m not in RJ_CONFIGS]
    if unknown:
        p.error(f"unknown methods {unknown}; known: {list(RJ_CONFIGS)}")
    if a.lanes < 2:
        p.error("--lanes must be >= 2")
    return a


# ----------------------------------------------------------------------------- machine


def _cpu_model():
    try:
        with open("/proc/cpuinfo") as fh:
            info = fh.read()
        for line in info.splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
        for line in out.splitlines():
            if line.startswith("Model name"):
                return line.split(":", 1)[1].strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return platform.processor() or "unknown"


def _simd():
    try:
        with open("/proc/cpuinfo") as fh:
            flags = next((ln for ln in fh if ln.startswith("flags")), "").split()
    except OSError:
        return "unknown"
    return next((x for x in ("avx512f", "avx2", "avx", "sse4_2") if x in flags), "none listed")


def _version(name):
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def _git():
    """Commit of the source tree and whether rattlejax/ differs from it (None outside git)."""
    try:
        run = lambda *a: subprocess.run(["git", "-C", HERE, *a], capture_output=True, text=True, timeout=10)
        head = run("rev-parse", "--short", "HEAD").stdout.strip()
        dirty = bool(run("status", "--porcelain", "--", "../rattlejax").stdout.strip())
        return dict(commit=head or None, rattlejax_modified=dirty)
    except (OSError, subprocess.SubprocessError):
        return dict(commit=None, rattlejax_modified=None)


def machine_info():
    import jax

    devs = jax.devices()
    return dict(
        cores=os.cpu_count(),
        cpu_model=_cpu_model(),
        widest_simd=_simd(),
        platform=platform.platform(),
        python=platform.python_version(),
        versions={
            k: _version(k)
            for k in ("rattlejax", "jax", "jaxlib", "diffrax", "equinox", "numpy", "scipy", "numba", "llvmlite")
        },
        jax_devices=f"{len(devs)} x {devs[0].platform}",
        xla_flags=os.environ.get("XLA_FLAGS", ""),
        load_average_start=list(os.getloadavg()),
        source=_git(),
    )


# ----------------------------------------------------------------------------- timing


class _CompileWatch:
    """Sums JAX's compile-phase durations (tracing, lowering, XLA compile) while active."""

    EVENTS = {
        "/jax/core/compile/jaxpr_trace_duration": "trace_s",
        "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower_s",
        "/jax/core/compile/backend_compile_duration": "xla_compile_s",
    }
    _installed = None

    def __init__(self):
        import jax

        self.acc = None
        if _CompileWatch._installed is None:
            _CompileWatch._installed = self
            jax.monitoring.register_event_duration_secs_listener(self._listen)
        self.shared = _CompileWatch._installed

    def _listen(self, name, duration, **kw):
        key = self.EVENTS.get(name)
        if key is not None and self.acc is not None:
            self.acc[key] = self.acc.get(key, 0.0) + float(duration)

    def run(self, fn):
        """Call fn(); return (result, wall seconds, compile-phase seconds by kind)."""
        self.shared.acc = {}
        t = time.perf_counter()
        try:
            out = fn()
        finally:
            el = time.perf_counter() - t
            acc, self.shared.acc = self.shared.acc, None
        return out, el, acc


def _best_of(fn, repeat, watch=None):
    """Warm call first when it compiles, then `repeat` timed calls; the fastest is kept."""
    if watch is None:
        t = time.perf_counter()
        out = fn()
        first = time.perf_counter() - t
        compiled = None
    else:
        out, first, compiled = watch.run(fn)
    times = []
    if compiled is None or compiled:
        pass  # the first call compiled (or we cannot tell): it does not count
    else:
        times.append(first)
    extra_compile = {}
    while len(times) < repeat:
        if watch is None:
            t = time.perf_counter()
            out = fn()
            times.append(time.perf_counter() - t)
        else:
            out, el, c = watch.run(fn)
            times.append(el)
            for k, v in c.items():
                extra_compile[k] = extra_compile.get(k, 0.0) + v
    best = min(times)
    return out, dict(
        s=best,
        runs_s=times,
        first_call_s=first,
        compile_s=max(first - best, 0.0) if (compiled is None or compiled) else 0.0,
        compile_phases=compiled or {},
        compiled_during_timed_runs=extra_compile,
    )


# ----------------------------------------------------------------------------- tools


def task(args):
    import rattlejax as rj

    freqs = np.linspace(F_LO, F_HI, args.lanes)
    err_idx = np.unique(np.round(np.linspace(0, args.lanes - 1, min(N_ERR_LANES, args.lanes))).astype(int))
    kind, spec = BODIES[args.body]
    body = rj.PRESETS[spec] if kind == "preset" else rj.Rattleback.solid_ellipsoid(*spec)
    return dict(
        body=body,
        name=args.body,
        freqs=freqs,
        err_idx=err_idx,
        t1=float(args.t1),
        y0=np.asarray(rj.upright_state()),
    )


def reference(T, watch):
    import rattlejax as rj

    f = T["freqs"][T["err_idx"]]
    ds, info = _best_of(
        lambda: rj.sweep(T["body"], f, t1=T["t1"], method="dopri8", rtol=1e-12, atol=1e-14, progress=False), 1, watch
    )
    tight = rj.sweep(T["body"], f, t1=T["t1"], method="dopri8", rtol=1e-13, atol=1e-15, progress=False)
    r12, r13 = np.asarray(ds.spin.values, np.float64), np.asarray(tight.spin.values, np.float64)
    converged = np.abs(r12 - r13) < CONVERGED
    T["err_idx"] = T["err_idx"][converged]  # both tools are judged on the lanes whose reference converged
    return r12[converged], dict(
        method="rattlejax.sweep dopri8, rtol 1e-12, atol 1e-14; kept where an rtol 1e-13 one agrees to "
        f"{CONVERGED:g} rad/s",
        lanes=int(converged.sum()),
        lanes_left_out=f[~converged].tolist(),
        freqs_hz=f[converged].tolist(),
        **info,
    )


#: (tool, method, setting) -> a callable that reruns that configuration (for the paired timing)
_TIMERS: dict = {}


def _key(r):
    return (r["tool"], r["method"], r["setting"])


def _short_error(e):
    """One line for a table: the innermost `SomeError: message` line of the text, else the first line."""
    lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
    named = [ln for ln in lines if re.match(r"^[\w.]+(Error|Exception): ", ln)]
    text = named[-1] if named else (lines[0] if lines else "")
    return f"{type(e).__name__}: {text}"[:300].replace("|", "/")


def run_rattlejax(T, ref, args, watch, log):
    import rattlejax as rj

    rows = []
    configs = [("default", "(no options)", {})]
    for m in args.methods:
        cfgs = RJ_CONFIGS[m]
        if args.quick:
            cfgs = cfgs[len(cfgs) // 2 : len(cfgs) // 2 + 1]
        configs += [(m, label, dict(method=m, **kw)) for label, kw in cfgs]
    if "dopri8" not in args.methods:
        configs = configs[1:]  # the default is the adaptive dopri8: measured only with it
    for method, label, kw in configs:
        row = dict(tool="rattlejax", method=method, setting=label, kwargs=kw)
        try:
            ds, info = _best_of(
                lambda: rj.sweep(T["body"], T["freqs"], t1=T["t1"], progress=False, **kw), args.repeat, watch
            )
        except Exception as e:  # a configuration the sweep rejects or fails on: report it, keep going
            row["error"] = _short_error(e)
            row["error_full"] = str(e)[-4000:]
            rows.append(row)
            log(f"rattlejax {method} {label}: FAILED: {row['error']}")
            continue
        _TIMERS[_key(row)] = lambda kw=kw: rj.sweep(T["body"], T["freqs"], t1=T["t1"], progress=False, **kw)
        spin = np.asarray(ds.spin.values, np.float64)
        row.update(
            info,
            lanes=int(spin.size),
            lanes_per_s=spin.size / info["s"],
            max_err=float(np.max(np.abs(spin[T["err_idx"]] - ref))),
            steps_per_lane=float(np.mean(ds.num_steps.values)),
            failed=int(np.sum(ds.failed.values)),
            computed_with=json.loads(ds.attrs.get("computed_with", "{}")),
        )
        rows.append(row)
        log(
            f"rattlejax {method:13s} {label:13s} {row['lanes_per_s']:9.1f} lanes/s  err {row['max_err']:.1e}  "
            f"compile {row['compile_s']:.1f} s"
        )
    return rows


class NumbaAnchor:
    """The numba anchor, compiled once; `time()` may be called again later (e.g. after the
    rattlejax runs) so that its best time sees the same machine load as the others."""

    def __init__(self, T, ref, args, log):
        import numba
        import numba_baseline as nb

        self.nb, self.T, self.ref, self.args, self.log = nb, T, ref, args, log
        self.threads = min(os.cpu_count() or 1, numba.config.NUMBA_NUM_THREADS)
        numba.set_num_threads(self.threads)
        t = time.perf_counter()
        self.rhs_diff = nb.check_rhs(n_cases=50 if args.quick else 200)
        self.check_s = time.perf_counter() - t
        f = T["freqs"]
        self.P = nb.lane_params(T["body"], f, AMPLITUDE)
        self.Y0 = np.ascontiguousarray(np.broadcast_to(T["y0"], (f.size, 6)))
        self.fb = nb.fastest_mode_hz(T["body"])
        t = time.perf_counter()
        nb.spin_kernel(self.P[:2], self.Y0[:2], np.array([4, 4]), 0.01)  # compiles (same dtypes and ranks)
        self.compile_s = time.perf_counter() - t
        self.rows = []

    def time(self):
        nb, T, f = self.nb, self.T, self.T["freqs"]
        spps = NUMBA_SPP[2:3] if self.args.quick else NUMBA_SPP
        first_pass = not self.rows
        for j, spp in enumerate(spps):
            n = nb.lane_steps(f, self.fb, T["t1"], spp)
            # two passes (before and after rattlejax): half the timed runs in each, so that every
            # tool gets `--repeat` timed runs in all
            spin, info = _best_of(lambda: nb.spin_kernel(self.P, self.Y0, n, T["t1"]), max(1, self.args.repeat // 2))
            rate = f.size / info["s"]
            if first_pass:
                row = {
                    **info,
                    **dict(
                        tool="numba",
                        method="DOP853 fixed",
                        setting=f"spp {spp}",
                        threads=self.threads,
                        lanes=int(f.size),
                        max_err=float(np.max(np.abs(spin[T["err_idx"]] - self.ref))),
                        steps_per_lane=float(n.mean()),
                        failed=0,
                        compile_s=self.compile_s,
                        pass_lanes_per_s=[],
                    ),
                }
                self.rows.append(row)
            else:
                row = self.rows[j]
                row["runs_s"] = row["runs_s"] + info["runs_s"]
                row["s"] = min(row["s"], info["s"])
            row["pass_lanes_per_s"].append(rate)
            _TIMERS[_key(row)] = lambda n=n: nb.spin_kernel(self.P, self.Y0, n, T["t1"])
            row["lanes_per_s"] = f.size / row["s"]
            row["ns_per_rhs_per_thread"] = row["s"] * self.threads / (nb.N_STAGES * n.sum()) * 1e9
            self.log(
                f"numba         spp {spp:<9d} {rate:9.1f} lanes/s  err {row['max_err']:.1e}  "
                f"({info['s'] * self.threads / (nb.N_STAGES * n.sum()) * 1e9:.0f} ns per RHS per thread)"
            )
        return self.rows

    def summary(self):
        return dict(
            threads=self.threads,
            rhs_max_rel_diff=self.rhs_diff,
            rhs_check_s=self.check_s,
            compile_s=self.compile_s,
            body_mode_hz=self.fb,
            passes=len(self.rows[0]["pass_lanes_per_s"]) if self.rows else 0,
        )


def run_scipy(T, ref, args, log):
    import jax.numpy as jnp
    from scipy_baseline import make_rhs, scipy_lane

    import rattlejax as rj

    body = T["body"]
    y = np.array([0.3, -0.2, 5.0, 0.05, 0.03, -np.sqrt(1 - 0.05**2 - 0.03**2)])
    m = rj.Model(body, rj.Sinusoid(AMPLITUDE, 19.0))
    want = np.asarray(rj.vector_field(0.37, jnp.asarray(y), m))
    rhs_diff = float(
        np.max(np.abs(np.array(make_rhs(body, AMPLITUDE, 19.0)(0.37, list(y))) - want)) / np.max(np.abs(want))
    )
    n_l = args.scipy_lanes or (1 if args.quick else len(T["err_idx"]))
    pick = np.unique(np.round(np.linspace(0, len(T["err_idx"]) - 1, min(n_l, len(T["err_idx"])))).astype(int))
    rows = []
    rtols = SCIPY_RTOLS[1:2] if args.quick else SCIPY_RTOLS
    for rtol in rtols:
        t = time.perf_counter()
        errs, nfev, bad = [], [], 0
        for j in pick:
            s, nf, st = scipy_lane(
                body,
                T["freqs"][T["err_idx"][j]],
                method="DOP853",
                rtol=rtol,
                atol=rtol * 1e-2,
                t1=T["t1"],
                y0=T["y0"],
                accel_amplitude=AMPLITUDE,
                dtmax_periods=None,
            )
            errs.append(abs(s - ref[j]))
            nfev.append(nf)
            bad += int(st != 0)
        el = time.perf_counter() - t
        row = dict(
            tool="scipy",
            method="DOP853 adaptive",
            setting=f"rtol {rtol:.0e}",
            s=el,
            lanes=int(pick.size),
            lanes_per_s=pick.size / el,
            max_err=float(max(errs)),
            nfev_per_lane=float(np.mean(nfev)),
            failed=bad,
            compile_s=0.0,
        )
        rows.append(row)
        log(
            f"scipy         rtol {rtol:<8.0e} {row['lanes_per_s']:9.2f} lanes/s  err {row['max_err']:.1e}  "
            f"({pick.size} lanes)"
        )
    return rows, dict(rhs_max_rel_diff=rhs_diff, lanes=int(pick.size))


# ----------------------------------------------------------------------------- report


def frontier(rows, bands=BANDS):
    """Per band: the fastest successful row of each tool with max_err <= band."""
    out = []
    for band in bands:
        entry = dict(band=band)
        for tool in ("rattlejax", "numba", "scipy"):
            ok = [
                r
                for r in rows
                if r["tool"] == tool
                and "lanes_per_s" in r
                and not r.get("failed")
                and np.isfinite(r["max_err"])
                and r["max_err"] <= band
            ]
            entry[tool] = max(ok, key=lambda r: r["lanes_per_s"]) if ok else None
        rj_, nb_ = entry["rattlejax"], entry["numba"]
        entry["ratio_rattlejax_numba"] = rj_["lanes_per_s"] / nb_["lanes_per_s"] if rj_ and nb_ else None
        out.append(entry)
    return out


def paired(front, repeat, log):
    """Re-time each band's rattlejax and numba configurations alternately (numba, rattlejax,
    numba, rattlejax, ...), `repeat` runs each, and take the ratio of the best times: on a
    shared machine both then see the same load, which the separate passes above cannot promise."""
    for e in front:
        a, b = e["rattlejax"], e["numba"]
        if a is None or b is None or _key(a) not in _TIMERS or _key(b) not in _TIMERS:
            e["paired"] = None
            continue
        ta, tb = [], []
        for _ in range(max(repeat, 1)):
            for fn, acc in ((_TIMERS[_key(b)], tb), (_TIMERS[_key(a)], ta)):
                t = time.perf_counter()
                fn()
                acc.append(time.perf_counter() - t)
        L = a["lanes"]
        e["paired"] = dict(
            rattlejax_lanes_per_s=L / min(ta),
            numba_lanes_per_s=L / min(tb),
            ratio_rattlejax_numba=min(tb) / min(ta),
            rattlejax_runs_s=ta,
            numba_runs_s=tb,
        )
        log(
            f"paired at {e['band']:.0e}: rattlejax {L / min(ta):.1f}, numba {L / min(tb):.1f} lanes/s, "
            f"ratio {min(tb) / min(ta):.2f}"
        )
    return front


def _cfg(r):
    if r is None:
        return "none reaches it", "", ""
    name = r["setting"] if r["tool"] != "rattlejax" else f"`{r['method']}` {r['setting']}"
    return name, f"{r['lanes_per_s']:.3g}", f"{r['max_err']:.1e}"


def render(R):
    M = R["machine"]
    v = M["versions"]
    lines = [
        "# rattlejax sweep benchmark: accuracy/throughput frontier",
        "",
        f"Machine: {M['cores']} cores, {M['cpu_model']} (widest SIMD: {M['widest_simd']}), {M['platform']}; "
        f"load average {M['load_average_start'][0]:.2f} at start, {R['load_average_end'][0]:.2f} at end.",
        f"Versions: python {M['python']}, " + ", ".join(f"{k} {x}" for k, x in v.items() if x) + ".",
        f"JAX devices: {M['jax_devices']}" + (f" (XLA_FLAGS={M['xla_flags']})" if M["xla_flags"] else "") + ".",
        f"Source: commit {M['source']['commit']}"
        + (" with uncommitted changes under rattlejax/" if M["source"]["rattlejax_modified"] else "")
        + ".",
        f"Command: `{R['command']}`; total {R['total_s']:.0f} s.",
        "",
        f"Task: {R.get('body', 'paper-I')}, base {AMPLITUDE:g} m/s^2, conservative, {R['lanes']} frequencies {F_LO}-{F_HI} Hz, spin at "
        f"t1 = {R['t1']:g} s. Error: max |spin error| over {len(R['reference']['freqs_hz'])} of those lanes "
        f"against {R['reference']['method']}. Throughput: lanes/s, best of {R['repeat']} timed runs, compilation "
        "excluded (shown apart).",
        "",
        "## Frontier: fastest configuration of each tool at or below each error",
        "",
        "| max spin error <= (rad/s) | rattlejax | lanes/s | error | numba anchor | lanes/s | error "
        "| rattlejax / numba | scipy DOP853 | lanes/s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in R["frontier"]:
        a, b, c = _cfg(e["rattlejax"]), _cfg(e["numba"]), _cfg(e["scipy"])
        p = e.get("paired")
        if p:  # lanes/s and ratio from the alternating re-timing of the two
            a = (a[0], f"{p['rattlejax_lanes_per_s']:.3g}", a[2])
            b = (b[0], f"{p['numba_lanes_per_s']:.3g}", b[2])
            ratio = f"**{p['ratio_rattlejax_numba']:.2g}**"
        else:
            ratio = f"**{e['ratio_rattlejax_numba']:.2g}**" if e["ratio_rattlejax_numba"] else "-"
        lines.append(
            f"| {e['band']:.0e} | {a[0]} | {a[1]} | {a[2]} | {b[0]} | {b[1]} | {b[2]} | {ratio} | {c[0]} | {c[1]} |"
        )
    d = next((r for r in R["rows"] if r["tool"] == "rattlejax" and r["method"] == "default"), None)
    nbinfo = R.get("numba", {})
    lines += [
        "",
        "rattlejax and numba lanes/s in this table come from re-timing the two configurations of each "
        "band alternately in the same minute (their ratio is the one to quote on a shared machine); "
        "the table below has the first measurement of every configuration.",
    ]
    if d is not None and "lanes_per_s" in d:
        lines.append(
            f"rattlejax with no options (`rattlejax.sweep(body, freqs)`): {d['lanes_per_s']:.3g} lanes/s "
            f"at error {d['max_err']:.1e}."
        )
    ran = next((r.get("computed_with") for r in R["rows"] if r["tool"] == "rattlejax" and r.get("computed_with")), None)
    if ran:
        where = (
            f'{ran["workers"]} local worker processes (`executor="auto"`, one single-threaded process per core)'
            if "WorkerPool" in str(ran.get("executor"))
            else f"{ran.get('devices', '?')} JAX device(s) in one process ({ran.get('executor')})"
        )
        lines.append(f"rattlejax sweeps ran on {where}.")
    elif d is not None:
        lines.append(
            f"rattlejax with no options (`rattlejax.sweep(body, freqs)`) failed: {str(d.get('error')).rstrip('.')}."
        )
    if "threads" in nbinfo:
        lines.append(
            f"numba anchor: {nbinfo['threads']} threads; its right-hand side equals "
            f"`rattlejax.vector_field` to {nbinfo['rhs_max_rel_diff']:.1e} (relative, random states and "
            f"bodies); compile {nbinfo['compile_s']:.1f} s; timed before and after the rattlejax runs, "
            "the best of both passes kept."
        )
    elif nbinfo.get("skipped"):
        lines.append(f"numba anchor skipped ({nbinfo['skipped']}).")
    lines += [
        "",
        "## Every configuration",
        "",
        "| tool | configuration | lanes/s | max spin error | steps per lane | compile (s) | failed lanes |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in R["rows"]:
        cfg = f"`{r['method']}` {r['setting']}" if r["tool"] == "rattlejax" else f"{r['method']}, {r['setting']}"
        if "lanes_per_s" not in r:
            lines.append(f"| {r['tool']} | {cfg} | failed: {r.get('error', '?')} | | | | |")
            continue
        steps = f"{r['steps_per_lane']:.0f}" if "steps_per_lane" in r else f"{r.get('nfev_per_lane', 0):.0f} RHS evals"
        extra = f" ({r['lanes']} lanes)" if r["tool"] == "scipy" else ""
        if len(r.get("pass_lanes_per_s", ())) > 1:
            extra = " (passes: " + " / ".join(f"{x:.3g}" for x in r["pass_lanes_per_s"]) + " lanes/s)"
        lines.append(
            f"| {r['tool']} | {cfg}{extra} | {r['lanes_per_s']:.3g} | {r['max_err']:.1e} | {steps} "
            f"| {r.get('compile_s', 0.0):.1f} | {r.get('failed', 0)} |"
        )
    lines.append("")
    return "\n".join(lines)


def main(argv=None):
    args = parse_args(argv)
    if args.host_devices:
        if "jax" in sys.modules:
            raise SystemExit("--host-devices must be given before jax is imported (run this file directly)")
        os.environ["XLA_FLAGS"] = (
            os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={args.host_devices}"
        ).strip()
    # rattlejax before jax: it gives JAX one CPU device per core (as a user gets by default)
    import rattlejax  # noqa: F401

    t_start = time.perf_counter()

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    R = dict(
        machine=machine_info(),
        lanes=args.lanes,
        body=args.body,
        t1=args.t1,
        repeat=args.repeat,
        command="python benchmarks/run.py " + " ".join(argv if argv is not None else sys.argv[1:]),
    )
    log(f"{R['machine']['cores']} cores, {R['machine']['cpu_model']}, load {R['machine']['load_average_start']}")
    watch = _CompileWatch()
    T = task(args)
    ref, R["reference"] = reference(T, watch)
    log(f"reference: {R['reference']['first_call_s']:.1f} s")
    anchor = None
    if not args.no_numba:
        try:
            anchor = NumbaAnchor(T, ref, args, log)
        except ImportError as e:
            log(f"numba anchor skipped: {e} (install the bench extra: pip install -e '.[bench]')")
            R["numba"] = dict(skipped=str(e))
    if anchor is not None:
        anchor.time()
    rows = run_rattlejax(T, ref, args, watch, log)
    if anchor is not None:
        log("numba again, after rattlejax (the best of both passes is kept)")
        rows = anchor.time() + rows
        R["numba"] = anchor.summary()
    if not args.no_scipy:
        sc_rows, R["scipy"] = run_scipy(T, ref, args, log)
        rows += sc_rows
    R["rows"] = rows
    R["frontier"] = paired(frontier(rows), args.repeat, log)
    R["load_average_end"] = list(os.getloadavg())
    R["total_s"] = time.perf_counter() - t_start
    md = render(R)
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "results.md"), "w") as fh:
        fh.write(md)
    with open(os.path.join(args.out, "results.json"), "w") as fh:
        json.dump(R, fh, indent=1, default=lambda x: x.tolist() if hasattr(x, "tolist") else str(x))
    print(md)
    return R


if __name__ == "__main__":
    main()
