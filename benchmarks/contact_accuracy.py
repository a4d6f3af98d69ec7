"""The error estimate of contact sweep lanes, measured against tight references.

Every case (paper-I and two random admissible bodies, 1.2 g and 2 g, two frequencies,
restitution 0 and 0.3, mu 0.3, `paper_drag("cgs")`, 3 s from `upright_state()`) is run by
the contact integrator at the sweep's default rtol 1e-8 / atol 1e-10 (the lane), at 16, 64
and 256 times looser tolerances (candidate companions), and at rtol 1e-11 and 1e-12 (the
references; atol 100 times smaller). The spin at t1 and its mean over the window 1.5-3 s,
the mode-change counts and the smallest normalised event crossing rate of every run are
written to `benchmarks/contact_accuracy.json`; `--report` prints the table of estimate
against actual error for each companion ratio from that file.

    python benchmarks/contact_accuracy.py            # about 10-15 minutes on one core
    python benchmarks/contact_accuracy.py --report   # the tables, from the JSON
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "contact_accuracy.json")

T1 = 3.0
WINDOW = (1.5, 3.0)
RTOL, ATOL = 1e-8, 1e-10
RATIOS = (16.0, 64.0, 256.0)
REFS = (1e-11, 1e-12)
G = 9.81
#: Step limit of every run here (the runs that finish take 2,000-15,000 steps; a run that
#: reaches it is reported with status 1).
MAX_STEPS = 40_000


def bodies():
    import rattlejax as rj

    sys.path.insert(0, os.path.join(HERE, "..", "tests"))
    from conftest import random_body

    rng = np.random.default_rng(20261213)  # the tests' seed (conftest's `rng`)
    out = [("paper-I", rj.PRESETS["paper-I"], (12.0, 18.0))]
    for i in range(2):
        b = random_body(rng)
        fr = float(rj.predicted_resonance_hz(b))
        out.append((f"random-{i + 1}", b, (round(0.65 * fr, 2), round(0.9 * fr, 2))))
    return out


def run_case(body, A, f, mu, e, rtol, atol, dtmax_factor=1.0):
    import jax.numpy as jnp

    import rattlejax as rj
    from rattlejax import _contact as C

    model = rj.Model(body, rj.Sinusoid(A, f), rj.paper_drag("cgs"), contact=rj.CoulombContact(mu, e))
    y0 = C.contact_state(rj.upright_state(), body)
    x = lambda v: jnp.asarray(v, jnp.float64)  # noqa: E731
    t = time.perf_counter()
    tr = C.run_jit(
        model,
        y0,
        x(0.0),
        x(T1),
        jnp.array([T1]),
        x(rtol),
        x(atol),
        x(0.1 * dtmax_factor / f),
        MAX_STEPS,
        8,
        window=jnp.array(WINDOW),
    )
    spin_t1 = float(-np.dot(np.asarray(tr.y_end[:3]), np.asarray(tr.y_end[3:6])))
    return dict(
        rtol=rtol,
        dtmax_factor=dtmax_factor,
        max_steps=MAX_STEPS,
        status=int(tr.status),
        t_end=float(tr.t_end),
        spin_t1=spin_t1,
        spin_window=float(tr.window_integral) / (WINDOW[1] - WINDOW[0]),
        kinds=np.asarray(tr.kinds).tolist(),
        impacts=int(tr.impacts),
        steps=int(tr.steps),
        rejected=int(tr.rejected),
        min_event_rate=np.asarray(tr.min_event_rate).tolist(),
        min_decision_margin=float(tr.min_decision_margin),
        mode_time=np.asarray(tr.mode_time).tolist(),
        wall_s=time.perf_counter() - t,
    )


def measure():
    import jax

    jax.config.update("jax_enable_x64", True)
    cases = []
    if os.path.exists(OUT):  # resume: keep the cases already measured
        with open(OUT) as fh:
            cases = json.load(fh)["cases"]
    done = {(c["body"], c["A"], c["f"], c["e"]) for c in cases}
    by_name = {name: body for name, body, _ in bodies()}
    for c in cases:  # measured before the grazing measures were kept: the lane again, for them
        if "min_decision_margin" not in c["runs"][0]:
            again = run_case(by_name[c["body"]], c["A"], c["f"], c["mu"], c["e"], RTOL, ATOL)
            for k in ("min_event_rate", "min_decision_margin"):
                c["runs"][0][k] = again[k]
    with open(OUT, "w") as fh:
        json.dump(dict(t1=T1, window=WINDOW, rtol=RTOL, ratios=RATIOS, refs=REFS, cases=cases), fh)
    for name, body, freqs in bodies():
        for A in (1.2 * G, 2.0 * G):
            for f in freqs:
                for e in (0.0, 0.3):
                    if (name, A, f, e) in done:
                        continue
                    runs = [run_case(body, A, f, 0.3, e, RTOL, ATOL)]
                    runs += [run_case(body, A, f, 0.3, e, RTOL * r, ATOL * r) for r in RATIOS]
                    runs += [run_case(body, A, f, 0.3, e, rt, rt * 1e-2) for rt in REFS]
                    case = dict(body=name, A=A, f=f, mu=0.3, e=e, runs=runs)
                    cases.append(case)
                    print(name, f"{A / G:.1f} g", f, e, [(round(r["spin_window"], 6), r["status"]) for r in runs])
                    sys.stdout.flush()
                    with open(OUT, "w") as fh:
                        json.dump(dict(t1=T1, window=WINDOW, rtol=RTOL, ratios=RATIOS, refs=REFS, cases=cases), fh)


#: Companions with a doubled largest step too (the lane's own steps are often limited by
#: the largest step, a tenth of the period, at every tolerance that a companion takes).
RATIOS2 = (16.0, 64.0)


def companions():
    """For every case: the lane again (with its grazing measures) and companions at
    `RATIOS2` times looser tolerances with twice the largest step, kept as `runs2`."""
    import jax

    jax.config.update("jax_enable_x64", True)
    with open(OUT) as fh:
        d = json.load(fh)
    by_name = {name: body for name, body, _ in bodies()}
    for c in d["cases"]:
        if "runs2" in c:
            continue
        b = by_name[c["body"]]
        c["runs2"] = [run_case(b, c["A"], c["f"], c["mu"], c["e"], RTOL, ATOL)] + [
            run_case(b, c["A"], c["f"], c["mu"], c["e"], RTOL * r, ATOL * r, 2.0) for r in RATIOS2
        ]
        print(c["body"], c["A"], c["f"], c["e"], [round(r["spin_window"], 7) for r in c["runs2"]], flush=True)
        with open(OUT, "w") as fh:
            json.dump({**d, "ratios2": RATIOS2}, fh)


def _rates(run):
    """The grazing measures of a run: the smallest crossing rate of an event that ended a
    rolling or slipping phase, and the smallest decision margin."""
    r = np.asarray(run["min_event_rate"], float)
    rate = float(r) if r.ndim == 0 else float(np.min(r[:2]))
    return rate, float(run.get("min_decision_margin", np.nan))


def rows(d, key):
    """One row per case: the lane, the actual error against the tightest reference that
    reached t1, whether the two references agree (to a tenth of that error), and per
    companion ratio its estimate (inf where the companion failed) and whether its mode
    sequence differs from the lane's."""
    out = []
    for c in d["cases"]:
        lane, comps, r11, r12 = c["runs"][0], c["runs"][1:-2], c["runs"][-2], c["runs"][-1]
        refs_ok = [r for r in (r12, r11) if r["status"] == 0]
        ref = refs_ok[0] if refs_ok else None
        actual = abs(lane[key] - ref[key]) if ref is not None and lane["status"] == 0 else np.nan
        agree = r11["status"] == 0 and r12["status"] == 0 and abs(r11[key] - r12[key]) <= max(actual / 10, 1e-12)
        ests = [abs(lane[key] - k[key]) if k["status"] == 0 else np.inf for k in comps]
        differ = [k["status"] == 0 and (k["kinds"] != lane["kinds"] or k["impacts"] != lane["impacts"]) for k in comps]
        rate, tie = _rates(c["runs2"][0] if "runs2" in c else lane)
        for k in c.get("runs2", [])[1:]:
            ests.append(abs(lane[key] - k[key]) if k["status"] == 0 else np.inf)
            differ.append(k["status"] == 0 and (k["kinds"] != lane["kinds"] or k["impacts"] != lane["impacts"]))
        out.append(
            dict(case=c, lane=lane, actual=actual, verifiable=agree, ests=ests, differ=differ, rate=rate, tie=tie)
        )
    return out


def summary(d, key):
    """Per companion: the worst actual / estimate over the converged cases (the companion's
    mode sequence equal to the lane's, references that agree), the cases it flags, and the
    companions that failed."""
    rs = rows(d, key)
    cols = [f"x{r:g}" for r in d["ratios"]] + [f"x{r:g}, 2 dtmax" for r in d.get("ratios2", [])]
    print(f"\n{key}:")
    for i, name in enumerate(cols):
        conv = [r for r in rs if r["verifiable"] and not r["differ"][i] and np.isfinite(r["ests"][i])]
        worst = max((r["actual"] / max(r["ests"][i], 1e-300) for r in conv), default=np.nan)
        flagged = sum(1 for r in rs if r["differ"][i])
        failed = sum(1 for r in rs if not np.isfinite(r["ests"][i]))
        print(
            f"  companion {name}: {len(conv)} converged cases, worst actual/estimate {worst:.2f}; "
            f"{flagged} flagged (mode sequence differs), {failed} companions failed"
        )


def report():
    with open(OUT) as fh:
        d = json.load(fh)
    for key in ("spin_window", "spin_t1"):
        summary(d, key)
        print(
            f"\n{key}: actual = |lane - reference|; est = |lane - companion| (inf: the companion failed); "
            "D: the companion's mode sequence differs"
        )
        cols = [f"est x{r:g}" for r in d["ratios"]] + [f"est x{r:g}, 2 dtmax" for r in d.get("ratios2", [])]
        head = " | ".join(cols)
        print(f"| body | A | f (Hz) | e | lane | steps | impacts | actual | refs agree | {head} | D | rate | tie |")
        print("|" + "---|" * (12 + len(cols)))
        for r in rows(d, key):
            c, lane = r["case"], r["lane"]
            print(
                f"| {c['body']} | {c['A'] / G:.1f} g | {c['f']:g} | {c['e']:g} | "
                + (f"{lane[key]:.6g}" if lane["status"] == 0 else f"failed ({lane['status']})")
                + f" | {lane['steps']} | {lane['impacts']} | {r['actual']:.1e} | {'yes' if r['verifiable'] else 'no'} | "
                + " | ".join(f"{x:.1e}" for x in r["ests"])
                + f" | {''.join('y' if x else 'n' for x in r['differ'])} | {r['rate']:.2g} | {r['tie']:.2g} |"
            )


if __name__ == "__main__":
    p = argparse.ArgumentParser()
    p.add_argument("--report", action="store_true")
    p.add_argument("--companions", action="store_true", help="add the companions with a doubled largest step")
    a = p.parse_args()
    if a.report:
        report()
    elif a.companions:
        companions()
        report()
    else:
        measure()
        report()
