"""MuJoCo as a benchmark and a cross-check: the paper-I rattleback on a vibrating platform in
MuJoCo, beside rattlejax (rolling model, and `CoulombContact` with slip, flight and impacts)
and the numba anchor (`numba_baseline.py`).

The MuJoCo model (`mjcf`): the ellipsoid (semi-axes a1, a2, a3, centred at (0, 0, -h) from the
centre of mass, body axes as in rattlejax: b3 down when upright) on a free joint, its inertia
`body.inertia_matrix` about the centre of mass, and a plane. The simulation runs in the
platform's frame, as rattlejax's does: the plane is fixed and the body feels, besides
gravity, the frame's inertial force -M a(t) e_z at its centre of mass (a motor on the free
joint's vertical axis; the body's frame origin is its centre of mass, so the force has no
torque). In each step the force is the exact mean of -M A cos(2 pi f t) over the step, so the
platform's motion is the sinusoid exactly (up to MuJoCo's integrator), with no actuator
dynamics or mocap velocity. The paper's quadratic drag (`rattlejax.paper_drag("cgs")`, force
and torque on body-axis velocity components) is applied through `xfrc_applied` before each
step (between `mj_step1` and `mj_step2`); the runs without drag (the conservative model, the
numba anchor's task) use `mujoco.rollout`, multi-threaded, all in C.

Contacts:

- **tuned**: condim 3 (sliding friction only), elliptic cone, friction `mu`, `solref`
  (time constant 5e-4 s, damping ratio 1), default `solimp`, time step 2.5e-4 s (MuJoCo
  clamps the time constant to at least two steps);
- **stiffer**: time constant 2.5e-4 s, step 1.25e-4 s;
- **damped** (hopping only): time constant 5e-4 s, damping ratio 2;
- **default**: MuJoCo's defaults for the contact (`solref` 0.02 s / 1, pyramidal cone,
  condim 3) at the tuned step; **default condim 6**: the same with torsional and rolling
  friction (MuJoCo's default coefficients 0.005 m and 1e-4 m); **all defaults**: also
  MuJoCo's default time step (2 ms).

Measurements:

- (a) **rolling**, A = 3 m/s^2, a few frequencies around the 18 Hz resonance, t1 = 10 s: the
  spin at t1 with drag against `rattlejax.sweep(..., drag=paper_drag("cgs"))` (adaptive
  Dopri8 at rtol 1e-12 as the reference, and the default sweep); the conservative model in
  MuJoCo against rattlejax's conservative reference; throughput (lanes/s) of the
  conservative task: MuJoCo rollouts on 1 thread and on all cores, rattlejax's default sweep
  and the numba anchor (spp 12) on 1024 lanes 0.5-38 Hz, compilation apart.
- (b) **hopping**, A = 1.2, 1.5, 2 g at 18 Hz and 1.5 g at 12 Hz, with drag, mu 0.3 and 1,
  t1 = 3 s: the spin averaged over the last half and the flight fraction (MuJoCo: the
  fraction of steps whose contact force on the body is zero, read by a touch sensor; its
  touchdowns: steps where the force turns on), against `rattlejax.simulate` with
  `CoulombContact(mu, 0)` (a plastic impact, the nearest to MuJoCo's damped contact; MuJoCo's
  own restitution is measured by a flat drop, `restitution`), rtol 1e-8, atol 1e-10, at most
  `--hop-max-steps` steps. Each case runs again in rattlejax at a 100x tighter tolerance (rtol
  1e-10, atol 1e-12, at most `--hop-tight-max-steps` steps) over the same window: where the
  spin at t1 agrees between the two to `CONVERGED_SPIN_REL` (1 %), the case counts as
  converged; where it does not, the run's spin depends on the tolerance (many impacts, each one
  amplifying the difference), and only its statistics over the window compare with MuJoCo. A
  rattlejax run that stops early (at its step limit, or where its steps collapse to round-off)
  is compared over the part it ran.
- (c) **MuJoCo's contact phases** in one hopping case (1.5 g, 18 Hz, mu 0.3) at other time
  steps and time constants: the lengths of its contact phases and flights, the highest hop,
  the normal force while touching (`contact_resolution`).

Writes `mujoco_contact.json` (into `--out`, default this folder) and prints Markdown tables.
`--quick`: a smoke run of 1-1.5 minutes (2 frequencies, short horizons, 64 lanes, no numba).
`--only roll` runs (a) alone, `--only hop` runs (b), (c) and the restitution alone; either
updates only those entries of the existing `mujoco_contact.json` and keeps the others. The
file's `parts` says, for each part, the command, machine and source commit (`machine.source`,
`machine.versions.rattlejax`) that produced it; its top-level `command`, `machine` and
`wall_s` are those of the command that wrote it last.

Usage: `python benchmarks/mujoco_contact.py [--quick] [--only {roll,hop}] [--out DIR]
[--hop-max-steps N] [--hop-tight-max-steps N]`.
Needs the `bench` extra (`pip install -e ".[bench]"`: mujoco, numba).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
if HERE not in sys.path:
    sys.path.insert(0, HERE)

G = 9.81
A_ROLL = 3.0
TC_TUNED = 5e-4
#: name -> contact settings (time constant None: MuJoCo's default solref)
CONTACTS = {
    "tuned": dict(timeconst=TC_TUNED, dampratio=1.0, timestep=TC_TUNED / 2, cone="elliptic", condim=3),
    "stiffer": dict(timeconst=TC_TUNED / 2, dampratio=1.0, timestep=TC_TUNED / 4, cone="elliptic", condim=3),
    "damped": dict(timeconst=TC_TUNED, dampratio=2.0, timestep=TC_TUNED / 2, cone="elliptic", condim=3),
    "default": dict(timeconst=None, dampratio=None, timestep=TC_TUNED / 2, cone="pyramidal", condim=3),
    "default condim 6": dict(timeconst=None, dampratio=None, timestep=TC_TUNED / 2, cone="pyramidal", condim=6),
    "all defaults": dict(timeconst=None, dampratio=None, timestep=0.002, cone="pyramidal", condim=3),
}
ROLL_CONTACTS = ("tuned", "stiffer", "default", "default condim 6", "all defaults")
HOP_CONTACTS = ("tuned", "stiffer", "damped")
HOP_CASES = ((1.2, 18.0), (1.5, 18.0), (2.0, 18.0), (1.5, 12.0))  # (A in g, f in Hz)
HOP_MUS = (0.3, 1.0)
#: rattlejax's contact integrator tolerances in the hopping runs (its defaults, 1e-10 / 1e-12,
#: stop sooner at the step limit)
HOP_RTOL, HOP_ATOL = 1e-8, 1e-10
#: the 100x tighter check of each hopping case (rattlejax's default tolerances)
HOP_TIGHT_RTOL, HOP_TIGHT_ATOL = 1e-10, 1e-12
#: a case is converged where its spin at t1 agrees between the two tolerances to this fraction
CONVERGED_SPIN_REL = 1e-2
#: part of the benchmark (`--only`) -> the entries of mujoco_contact.json it writes
PARTS = {"roll": ("rolling",), "hop": ("restitution", "hopping", "contact_resolution")}
#: (time constant, time step) of MuJoCo's contact in `contact_resolution`, damping ratio 1
RESOLUTION = ((5e-4, 2.5e-4), (5e-4, 1.25e-4), (5e-4, 6.25e-5), (2.5e-4, 1.25e-4), (2e-3, 2.5e-4))


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="smoke run (1-1.5 minutes; numbers not meaningful)")
    p.add_argument("--out", default=HERE, help="folder for mujoco_contact.json (default benchmarks/)")
    p.add_argument(
        "--only",
        choices=tuple(PARTS),
        default=None,
        help="run one part (roll: (a); hop: (b), (c), restitution) and update only its entries of the existing JSON",
    )
    p.add_argument(
        "--hop-max-steps", type=int, default=None, help="rattlejax step limit per hopping run (default 25000)"
    )
    p.add_argument(
        "--hop-tight-max-steps",
        type=int,
        default=None,
        help="rattlejax step limit per hopping run at rtol 1e-10 (default 100000)",
    )
    a = p.parse_args(argv)
    if a.quick:
        a.roll_freqs, a.t1_roll, a.tput_lanes, a.mj_tput_lanes = (17.0, 18.0), 2.0, 64, 4
        a.hop_cases, a.hop_mus, a.t1_hop, a.numba = ((1.5, 18.0),), (0.3,), 0.5, False
    else:
        a.roll_freqs, a.t1_roll, a.tput_lanes, a.mj_tput_lanes = (
            (16.0, 17.0, 17.5, 18.0, 18.15, 18.5, 19.0, 20.0),
            10.0,
            1024,
            16,
        )
        a.hop_cases, a.hop_mus, a.t1_hop, a.numba = HOP_CASES, HOP_MUS, 3.0, True
    a.hop_max_steps = a.hop_max_steps or (5000 if a.quick else 25000)
    a.hop_tight_max_steps = a.hop_tight_max_steps or (20000 if a.quick else 100000)
    return a


# ----------------------------------------------------------------------------- the MuJoCo model


def _f(x) -> str:
    return repr(float(x))


def mjcf(body, *, mu, timeconst, dampratio, timestep, cone, condim, g=G) -> str:
    """MJCF text of the rattleback on the platform (platform frame: a fixed plane)."""
    a = np.asarray(body.semi_axes, np.float64)
    I = np.asarray(body.inertia_matrix, np.float64)
    h = float(body.com_offset)
    sol = "" if timeconst is None else f' solref="{_f(timeconst)} {_f(dampratio)}"'
    contact = f'condim="{condim}" friction="{_f(mu)} 0.005 0.0001"{sol}'
    half = 1.3 * float(a.max())
    return f"""<mujoco model="rattleback on a platform">
  <option timestep="{_f(timestep)}" gravity="0 0 {_f(-g)}" cone="{cone}"/>
  <worldbody>
    <geom name="platform" type="plane" size="0 0 1" {contact}/>
    <body name="rattleback" pos="0 0 0.1">
      <freejoint name="free"/>
      <inertial pos="0 0 0" mass="{_f(body.mass)}"
        fullinertia="{_f(I[0, 0])} {_f(I[1, 1])} {_f(I[2, 2])} {_f(I[0, 1])} {_f(I[0, 2])} {_f(I[1, 2])}"/>
      <geom name="shell" type="ellipsoid" size="{_f(a[0])} {_f(a[1])} {_f(a[2])}" pos="0 0 {_f(-h)}" {contact}/>
      <site name="contact_zone" type="box" size="{_f(half)} {_f(half)} {_f(half)}"/>
    </body>
  </worldbody>
  <actuator><motor name="frame_force" joint="free" gear="0 0 1 0 0 0"/></actuator>
  <sensor><touch name="normal_force" site="contact_zone"/></sensor>
</mujoco>"""


def build(body, name, mu):
    return build_with(body, mu, **CONTACTS[name])


def build_with(body, mu, **contact):
    import mujoco

    return mujoco.MjModel.from_xml_string(mjcf(body, mu=mu, **contact))


def _quat_up(u):
    """Quaternion (w, x, y, z) of a body-to-world rotation taking the body vector u to +z."""
    ez = np.array([0.0, 0.0, 1.0])
    axis = np.cross(u, ez)
    s, c = float(np.linalg.norm(axis)), float(u @ ez)
    if s < 1e-15:
        return np.array([1.0, 0, 0, 0]) if c > 0 else np.array([0.0, 1.0, 0, 0])
    ang = math.atan2(s, c)
    return np.r_[math.cos(ang / 2), math.sin(ang / 2) * axis / s]


def contact_vector(body, u):
    """rattlejax's r(u): centre of mass to the lowest point, body axes."""
    a2 = np.asarray(body.semi_axes, np.float64) ** 2
    Au = a2 * u
    return -Au / math.sqrt(u @ Au) - np.array([0.0, 0.0, float(body.com_offset)])


def initial_state(m, body, y0):
    """MuJoCo full-physics state of rattlejax's state y0 = (w, u): at rest on the plane
    (gap 0), u up, w in body axes (a free joint's angular velocity is in body axes)."""
    import mujoco

    d = mujoco.MjData(m)
    u = np.asarray(y0[3:], np.float64) / np.linalg.norm(y0[3:])
    d.qpos[:3] = (0.0, 0.0, -contact_vector(body, u) @ u)
    d.qpos[3:7] = _quat_up(u)
    d.qvel[3:6] = y0[:3]
    mujoco.mj_forward(m, d)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    s = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, s, spec)
    return s


def frame_force(mass, A, f, n, dt):
    """-M a(t) averaged over each of n steps of dt (N): the platform frame's inertial force."""
    om = 2 * np.pi * f
    s = np.sin(om * np.arange(n + 1) * dt)
    return -mass * A * np.diff(s) / (om * dt)


def spin_of_states(st):
    """n = -w . u from full-physics states (time, qpos[7], qvel[6], ...)."""
    w, x, y, z = (st[..., 4 + i] for i in range(4))
    u = np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)  # R^T e_z
    return -np.sum(u * st[..., 11:14], -1)


def rollout_spin(m, body, y0, freqs, A, t1, nthread):
    """Conservative lanes through mujoco.rollout (C, nthread threads): spin at t1 and wall time."""
    import mujoco
    from mujoco import rollout

    dt = m.opt.timestep
    n = int(round(t1 / dt))
    s0 = initial_state(m, body, y0)
    ctrl = np.stack([frame_force(float(body.mass), A, f, n, dt) for f in freqs])[:, :, None]
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    t, c = time.perf_counter(), time.process_time()
    st, _ = rollout.rollout(m, datas, np.tile(s0, (len(freqs), 1)), ctrl)
    wall = time.perf_counter() - t
    rollout_spin.cpu_s = time.process_time() - c
    assert abs(st[0, -1, 0] - n * dt) < 1e-9 * t1
    return spin_of_states(st[:, -1]), wall, n


def drag_run(m, body, y0, f, A, t1, drag):
    """One lane with the quadratic drag, stepped from Python: per-step spin (rad/s) and normal
    force (N) and gap (m, height of the lowest point; negative: penetration) of the state at
    the start of each step, the spin at t1, and the wall time."""
    import mujoco

    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, initial_state(m, body, y0), mujoco.mjtState.mjSTATE_FULLPHYSICS)
    dt = m.opt.timestep
    n = int(round(t1 / dt))
    force = frame_force(float(body.mass), A, f, n, dt).tolist()
    dv1, dv2, dv3 = (float(x) for x in np.asarray(drag.dv))
    dw1, dw2, dw3 = (float(x) for x in np.asarray(drag.dw))
    a1s, a2s, a3s = (float(x) ** 2 for x in np.asarray(body.semi_axes))
    h = float(body.com_offset)
    spin = np.empty(n)
    touch = np.empty(n)
    gap = np.empty(n)
    xmat, xipos, qvel, xfrc, ctrl, sens = d.xmat, d.xipos, d.qvel, d.xfrc_applied, d.ctrl, d.sensordata
    step1, step2 = mujoco.mj_step1, mujoco.mj_step2
    t = time.perf_counter()
    for k in range(n):
        step1(m, d)  # positions and velocities of this step's state
        r0, r1, r2, r3, r4, r5, r6, r7, r8 = xmat[1].tolist()
        vx, vy, vz, w1, w2, w3 = qvel.tolist()
        b1 = r0 * vx + r3 * vy + r6 * vz  # COM velocity in body axes (R^T v)
        b2 = r1 * vx + r4 * vy + r7 * vz
        b3 = r2 * vx + r5 * vy + r8 * vz
        f1, f2, f3 = -dv1 * abs(b1) * b1, -dv2 * abs(b2) * b2, -dv3 * abs(b3) * b3
        q1, q2, q3 = -dw1 * abs(w1) * w1, -dw2 * abs(w2) * w2, -dw3 * abs(w3) * w3
        xfrc[1] = (
            r0 * f1 + r1 * f2 + r2 * f3,
            r3 * f1 + r4 * f2 + r5 * f3,
            r6 * f1 + r7 * f2 + r8 * f3,
            r0 * q1 + r1 * q2 + r2 * q3,
            r3 * q1 + r4 * q2 + r5 * q3,
            r6 * q1 + r7 * q2 + r8 * q3,
        )
        ctrl[0] = force[k]
        step2(m, d)
        spin[k] = -(r6 * w1 + r7 * w2 + r8 * w3)
        touch[k] = sens[0]
        # height of the ellipsoid's lowest point: z + r(u) . u = z - sqrt(u . diag(a^2) u) - h u3
        gap[k] = float(xipos[1, 2]) - math.sqrt(a1s * r6 * r6 + a2s * r7 * r7 + a3s * r8 * r8) - h * r8
    wall = time.perf_counter() - t
    final = float(spin_of_states(np.r_[d.time, d.qpos, d.qvel]))
    return spin, touch, gap, final, wall


def flat_drop_restitution(body, name, v_in):
    """MuJoCo's effective restitution: the body, upright, lands flat at v_in (no gravity)."""
    import mujoco

    m = build(body, name, 1.0)
    m.opt.gravity[:] = 0.0
    d = mujoco.MjData(m)
    u = np.array([0.0, 0.0, -1.0])
    d.qpos[:3] = (0.0, 0.0, -contact_vector(body, u) @ u + 1e-7)
    d.qpos[3:7] = _quat_up(u)
    d.qvel[2] = -v_in
    touched = False
    for _ in range(int(50 * (CONTACTS[name]["timeconst"] or 0.02) / m.opt.timestep)):
        mujoco.mj_step(m, d)
        touched |= d.ncon > 0
        if touched and d.ncon == 0:
            return float(d.qvel[2] / v_in)
    return float("nan")


# ----------------------------------------------------------------------------- rattlejax side


def mode_time_between(sol, t_end, ta, tb):
    """Seconds rolling, slipping, in flight within [ta, tb] (clipped to t_end) from the transitions."""
    from rattlejax._contact import MODES

    names = [MODES[i] for i in range(3)]
    times = [0.0] + [t for t, _, _ in sol.transitions]
    modes = [names[int(np.asarray(sol.mode)[0])]] + [to for _, _, to in sol.transitions]
    times.append(max(t_end, times[-1]))
    out = dict.fromkeys(names, 0.0)
    for i, mode in enumerate(modes):
        lo, hi = max(times[i], ta), min(times[i + 1], tb, t_end)
        if hi > lo:
            out[mode] += hi - lo
    return out


def rj_hop(body, A, f, mu, t1, drag, max_steps, n_save, rtol=HOP_RTOL, atol=HOP_ATOL):
    import rattlejax as rj

    model = rj.Model(body, rj.Sinusoid(A, f), drag, contact=rj.CoulombContact(mu, 0.0))
    t = time.perf_counter()
    sol = rj.simulate(model, rj.upright_state(), t1, n_save=n_save, rtol=rtol, atol=atol, throw=False,
                      max_steps=max_steps)  # fmt: skip
    spin = np.asarray(sol.spin)
    wall = time.perf_counter() - t
    ts = np.asarray(sol.ts)
    ok = np.isfinite(spin)
    reached = float(ts[ok][-1])
    gap = np.asarray(sol.gap)
    normal = np.asarray(sol.normal_force)
    stop = {0: "completed", 1: "max steps", 2: "steps collapsed", 4: "non-finite state"}.get(
        int(sol.result), f"status {int(sol.result)}"
    )
    message = ""
    if int(sol.result) != 0:  # the same run again, for simulate's diagnosis of the stop (its error message)
        try:
            rj.simulate(model, rj.upright_state(), t1, n_save=n_save, rtol=rtol, atol=atol, max_steps=max_steps)
        except RuntimeError as e:
            message = str(e)
    return dict(
        sol=sol,
        ts=ts,
        spin=spin,
        gap=gap,
        normal=normal,
        ok=ok,
        reached=reached,
        wall_s=wall,
        stats=dict(sol.stats),
        stop=stop,
        stop_message=message,
    )


# ----------------------------------------------------------------------------- measurements


def rolling(a, body, y0, drag, log):
    import run as bench_run

    import rattlejax as rj

    freqs = np.asarray(a.roll_freqs)
    t1 = a.t1_roll
    R = dict(freqs_hz=freqs.tolist(), t1_s=t1, accel_amplitude=A_ROLL, mu=1.0)
    ref = {}
    for key, dr in (("drag", drag), ("conservative", None)):
        ds = rj.sweep(body, freqs, accel_amplitude=A_ROLL, t1=t1, drag=dr, method="dopri8", rtol=1e-12,
                      atol=1e-14, progress=False)  # fmt: skip
        ref[key] = np.asarray(ds.spin.values, np.float64)
        ds = rj.sweep(body, freqs, accel_amplitude=A_ROLL, t1=t1, drag=dr, progress=False)
        R[f"rattlejax_default_{key}"] = np.asarray(ds.spin.values, np.float64).tolist()
    R["reference_drag"] = ref["drag"].tolist()
    R["reference_conservative"] = ref["conservative"].tolist()
    R["reference"] = "rattlejax.sweep(method='dopri8', rtol=1e-12, atol=1e-14), rolling model"
    log(f"rolling reference (drag): {np.round(ref['drag'], 4)}")

    # with drag, one lane at a time from Python
    R["mujoco_drag"] = {}
    for name in ROLL_CONTACTS:
        m = build(body, name, 1.0)
        spins, walls, fl, pen = [], [], [], []
        for f in freqs:
            _, touch, gap, s1, w = drag_run(m, body, y0, f, A_ROLL, t1, drag)
            spins.append(s1)
            pen.append([float(-np.mean(gap[touch > 0])), float(-np.min(gap))])
            walls.append(w)
            fl.append(float(np.mean(touch == 0)))
        R["mujoco_drag"][name] = dict(
            spin=spins,
            error=(np.asarray(spins) - ref["drag"]).tolist(),
            wall_s=walls,
            lanes_per_s_1_thread=len(freqs) / sum(walls),
            steps=int(round(t1 / m.opt.timestep)),
            no_contact_fraction=fl,
            penetration_mean_max_m=pen,
        )
        log(f"mujoco {name:17s} drag: spin {np.round(spins, 3)}  ({len(freqs) / sum(walls):.2f} lanes/s)")

    # conservative, through rollouts on all cores
    nth = os.cpu_count() or 1
    R["mujoco_conservative"] = {}
    for name in ("tuned", "stiffer"):
        m = build(body, name, 1.0)
        s, w, n = rollout_spin(m, body, y0, freqs, A_ROLL, t1, nth)
        R["mujoco_conservative"][name] = dict(
            spin=s.tolist(), error=(s - ref["conservative"]).tolist(), wall_s=w, threads=nth, steps=n
        )
        log(f"mujoco {name:17s} conservative: error {np.round(s - ref['conservative'], 4)}")

    # throughput of the conservative task
    T = {}
    m = build(body, "tuned", 1.0)
    band = np.linspace(0.5, 38.0, a.mj_tput_lanes)
    for nt in sorted({1, nth}):
        _, w, n = rollout_spin(m, body, y0, band, A_ROLL, t1, nt)
        T[f"MuJoCo tuned, rollout, {nt} thread{'s' * (nt > 1)}"] = dict(
            lanes=len(band), wall_s=w, lanes_per_s=len(band) / w, steps_per_lane=n, cpu_s=rollout_spin.cpu_s,
            load_average=list(os.getloadavg()),
            error_max=float(np.max(np.abs(np.asarray(R["mujoco_conservative"]["tuned"]["error"])))),
        )  # fmt: skip
    wide = np.linspace(0.5, 38.0, a.tput_lanes)
    sweep = lambda: rj.sweep(body, wide, accel_amplitude=A_ROLL, t1=t1, progress=False)  # noqa: E731
    _, info = bench_run._best_of(sweep, 2)
    err = np.max(np.abs(np.asarray(R["rattlejax_default_conservative"]) - ref["conservative"]))
    T["rattlejax default sweep"] = dict(lanes=len(wide), wall_s=info["s"], lanes_per_s=len(wide) / info["s"],
                                        compile_s=info["compile_s"], error_max=float(err))  # fmt: skip
    if a.numba:
        import numba_baseline as nb

        nb.sweep_spin(body, wide[:2], steps_per_period=12, t1=0.01)  # compile
        (spin_nb, _), info = bench_run._best_of(
            lambda: nb.sweep_spin(body, wide, steps_per_period=12, t1=t1, accel_amplitude=A_ROLL), 2
        )
        s_nb, _ = nb.sweep_spin(body, freqs, steps_per_period=12, t1=t1, accel_amplitude=A_ROLL)
        T["numba anchor, DOP853 spp 12"] = dict(
            lanes=len(wide), wall_s=info["s"], lanes_per_s=len(wide) / info["s"],
            error_max=float(np.max(np.abs(s_nb - ref["conservative"]))), threads=int(nb.numba.get_num_threads()),
        )  # fmt: skip
    for k, v in T.items():
        log(f"throughput {k}: {v['lanes_per_s']:.3g} lanes/s, error {v['error_max']:.2g}")
    R["throughput_conservative"] = T
    return R


def hopping(a, body, y0, drag, log):
    t1 = a.t1_hop
    ta = t1 / 2
    n_save = int(round(400 * t1)) + 1
    rows = []
    # compile the contact integrator once per step limit (same shapes, a rolling run below g), timed apart
    warm = rj_hop(body, A_ROLL, 18.0, a.hop_mus[0], t1, drag, a.hop_max_steps, n_save)
    log(f"rattlejax contact run compiled and warm-up run in {warm['wall_s']:.1f} s")
    tight = dict(rtol=HOP_TIGHT_RTOL, atol=HOP_TIGHT_ATOL)
    warm_tight = rj_hop(body, A_ROLL, 18.0, a.hop_mus[0], t1, drag, a.hop_tight_max_steps, n_save, **tight)
    log(f"rattlejax contact run at rtol {HOP_TIGHT_RTOL:g}: compiled and warm-up run in {warm_tight['wall_s']:.1f} s")
    Mg = float(body.mass) * G
    for mu in a.hop_mus:
        models = {name: build(body, name, mu) for name in HOP_CONTACTS}
        for Ag, f in a.hop_cases:
            A = Ag * G
            rj = rj_hop(body, A, f, mu, t1, drag, a.hop_max_steps, n_save)
            rt = rj_hop(body, A, f, mu, t1, drag, a.hop_tight_max_steps, n_save, **tight)
            done = rj["reached"] >= t1 - 1e-9
            lo, hi = (ta, t1) if done else (rj["reached"] / 2, rj["reached"])
            sol = rj["sol"]
            mt = mode_time_between(sol, rj["reached"], lo, hi)
            mt_all = mode_time_between(sol, rj["reached"], 0.0, rj["reached"])
            win = (rj["ts"] >= lo - 1e-12) & (rj["ts"] <= hi + 1e-12) & rj["ok"]
            row = dict(
                accel_g=Ag, accel_amplitude=A, freq_hz=f, mu=mu, t1_s=t1, window_s=[lo, hi],
                rattlejax=dict(
                    restitution=0.0, reached_s=rj["reached"], completed=bool(done), stop=rj["stop"],
                    stop_message=rj["stop_message"],
                    spin_window_mean=float(np.mean(rj["spin"][win])), spin_end=float(rj["spin"][rj["ok"]][-1]),
                    flight_fraction_window=mt["flight"] / (hi - lo),
                    slipping_fraction_window=mt["slipping"] / (hi - lo),
                    flight_fraction_run=mt_all["flight"] / rj["reached"], impacts=int(sol.impacts),
                    transitions=len(sol.transitions), wall_s=rj["wall_s"], stats=rj["stats"],
                    max_gap_window_m=float(np.max(rj["gap"][win])),
                    flights_window=sum(1 for t, _, to in sol.transitions if to == "flight" and lo <= t < hi),
                    normal_force_min_over_Mg_window=float(np.min(rj["normal"][win]) / Mg),
                    normal_below_tenth_Mg_fraction_window=float(np.mean(rj["normal"][win] < 0.1 * Mg)),
                    rtol=HOP_RTOL, atol=HOP_ATOL, max_steps=a.hop_max_steps,
                ),
                rattlejax_tight=_tight_row(rt, t1, lo, hi, a.hop_tight_max_steps),
                load_average=list(os.getloadavg()),
                mujoco={},
            )  # fmt: skip
            r, r2 = row["rattlejax"], row["rattlejax_tight"]
            d_end = r2["spin_end"] - r["spin_end"]
            row["tolerance_check"] = dict(
                spin_end_difference=d_end,
                spin_end_relative_difference=abs(d_end) / max(abs(r2["spin_end"]), 1e-12),
                spin_window_mean_difference=r2["spin_window_mean"] - r["spin_window_mean"],
                flight_fraction_window_difference=r2["flight_fraction_window"] - r["flight_fraction_window"],
                converged=bool(
                    r["completed"] and r2["completed"] and abs(d_end) <= CONVERGED_SPIN_REL * abs(r2["spin_end"])
                ),
                criterion=f"both runs reach t1 and their spins at t1 agree to {CONVERGED_SPIN_REL:g} (relative)",
            )
            for name, m in models.items():
                spin, touch, gap, _, wall = drag_run(m, body, y0, f, A, t1, drag)
                tt = np.arange(spin.size) * m.opt.timestep
                w = (tt >= lo - 1e-12) & (tt < hi)
                run_ = tt < rj["reached"]
                on = touch > 0
                row["mujoco"][name] = dict(
                    spin_window_mean=float(np.mean(spin[w])), spin_end=float(spin[run_][-1]),
                    flight_fraction_window=float(np.mean(~on[w])), flight_fraction_run=float(np.mean(~on[run_])),
                    touchdowns_run=int(np.sum(on[1:][run_[1:]] & ~on[:-1][run_[1:]])),
                    flight_fraction_full=float(np.mean(~on[tt >= ta])), spin_mean_full=float(np.mean(spin[tt >= ta])),
                    max_gap_window_m=float(np.max(gap[w])), min_gap_window_m=float(np.min(gap[w])),
                    lift_offs_window=int(np.sum(~on[1:][w[1:]] & on[:-1][w[1:]])),
                    wall_s=wall, steps=int(spin.size),
                )  # fmt: skip
            rows.append(row)
            mj = row["mujoco"]["tuned"]
            log(
                f"hop {Ag:g} g {f:g} Hz mu {mu:g}: rattlejax to {r['reached_s']:.3g} s, spin {r['spin_window_mean']:.3g}, "
                f"flight {r['flight_fraction_window']:.3f}, {r['wall_s']:.1f} s; at rtol {HOP_TIGHT_RTOL:g} to "
                f"{r2['reached_s']:.3g} s, spin {r2['spin_window_mean']:.3g}, at t1 {r['spin_end']:.5g} / "
                f"{r2['spin_end']:.5g}, {r2['wall_s']:.1f} s | mujoco spin {mj['spin_window_mean']:.3g}, "
                f"flight {mj['flight_fraction_window']:.3f}, {mj['wall_s']:.2f} s"
            )
    return dict(t1_s=t1, window="last half of [0, t1], or of the part rattlejax ran", rows=rows,
                rattlejax_max_steps=a.hop_max_steps, rattlejax_first_call_s=warm["wall_s"],
                rattlejax_tight=dict(rtol=HOP_TIGHT_RTOL, atol=HOP_TIGHT_ATOL, max_steps=a.hop_tight_max_steps,
                                     first_call_s=warm_tight["wall_s"]))  # fmt: skip


def _tight_row(rt, t1, lo, hi, max_steps):
    """The tighter-tolerance run of a hopping case over the window [lo, hi] of the first."""
    sol = rt["sol"]
    end = min(hi, rt["reached"])
    win = (rt["ts"] >= lo - 1e-12) & (rt["ts"] <= end + 1e-12) & rt["ok"]
    mt = mode_time_between(sol, rt["reached"], lo, end)
    span = max(end - lo, 1e-300)
    return dict(
        rtol=HOP_TIGHT_RTOL, atol=HOP_TIGHT_ATOL, max_steps=max_steps, reached_s=rt["reached"],
        completed=bool(rt["reached"] >= t1 - 1e-9), stop=rt["stop"], stop_message=rt["stop_message"],
        window_s=[lo, end],
        spin_window_mean=float(np.mean(rt["spin"][win])) if win.any() else float("nan"),
        spin_end=float(rt["spin"][rt["ok"]][-1]), flight_fraction_window=mt["flight"] / span,
        slipping_fraction_window=mt["slipping"] / span, impacts=int(sol.impacts), transitions=len(sol.transitions),
        flights_window=sum(1 for t, _, to in sol.transitions if to == "flight" and lo <= t < end),
        max_gap_window_m=float(np.max(rt["gap"][win])) if win.any() else float("nan"),
        wall_s=rt["wall_s"], stats=rt["stats"],
    )  # fmt: skip


def contact_resolution(a, body, y0, drag, log):
    """How MuJoCo resolves the contact of one hopping case (1.5 g, 18 Hz, mu 0.3) at other time
    steps and time constants: its contact phases, flights and hops in the last half of t1."""
    Ag, f, mu = 1.5, 18.0, 0.3
    t1 = a.t1_hop
    out = []
    for tc, dt in RESOLUTION:
        m = build_with(body, mu, timeconst=tc, dampratio=1.0, timestep=dt, cone="elliptic", condim=3)
        spin, touch, gap, _, wall = drag_run(m, body, y0, f, Ag * G, t1, drag)
        w = np.arange(spin.size) * dt >= t1 / 2
        on = touch[w] > 0
        edges = np.flatnonzero(np.diff(on.astype(np.int8))) + 1  # first step of each new phase
        starts, ends = edges[:-1], edges[1:]
        lengths = ends - starts
        con, fl = lengths[on[starts]], lengths[~on[starts]]
        out.append(
            dict(
                timeconst=tc, timestep=dt, flight_fraction=float(np.mean(~on)), spin_mean=float(np.mean(spin[w])),
                contact_phases=int(con.size), contact_median_steps=float(np.median(con)) if con.size else None,
                flight_median_ms=1e3 * dt * float(np.median(fl)) if fl.size else None,
                max_hop_m=float(np.max(gap[w])), mean_normal_force_over_Mg_touching=float(
                    np.mean(touch[w][on]) / (float(body.mass) * G)) if on.any() else None, wall_s=wall,
            )
        )  # fmt: skip
        log(f"resolution tc {tc:g} dt {dt:g}: flight {out[-1]['flight_fraction']:.3f}, spin {out[-1]['spin_mean']:.2f}")
    return dict(accel_g=Ag, freq_hz=f, mu=mu, t1_s=t1, window_s=[t1 / 2, t1], rows=out)


# ----------------------------------------------------------------------------- report


def render(R):
    L = []
    ro = R["rolling"]
    names = list(ro["mujoco_drag"])
    L.append(
        f"**Rolling** (A = {ro['accel_amplitude']:g} m/s^2, spin at t1 = {ro['t1_s']:g} s, drag, MuJoCo friction 1; "
        "error against rattlejax's rolling reference, rad/s)\n"
    )
    L.append("| f (Hz) | rattlejax (rolling) | " + " | ".join(f"MuJoCo {n}" for n in names) + " |")
    L.append("|---|---|" + "---|" * len(names))
    for i, f in enumerate(ro["freqs_hz"]):
        cells = [f"{ro['mujoco_drag'][n]['spin'][i]:.3f} ({ro['mujoco_drag'][n]['error'][i]:+.3f})" for n in names]
        L.append(f"| {f:g} | {ro['reference_drag'][i]:.3f} | " + " | ".join(cells) + " |")
    L.append("")
    cons = ro["mujoco_conservative"]
    L.append(
        "Conservative model (no drag), MuJoCo rollouts - rattlejax reference, rad/s: "
        + "; ".join(f"{n}: " + ", ".join(f"{e:+.3f}" for e in cons[n]["error"]) for n in cons)
        + "\n"
    )
    L.append(
        f"| conservative task, t1 = {ro['t1_s']:g} s | lanes | lanes/s | max spin error near 18 Hz (rad/s) | CPU s / wall s |"
    )
    L.append("|---|---|---|---|---|")
    for k, v in ro["throughput_conservative"].items():
        cpu = f"{v['cpu_s'] / v['wall_s']:.2f}" if "cpu_s" in v else ""
        L.append(f"| {k} | {v['lanes']} | {v['lanes_per_s']:.3g} | {v['error_max']:.2g} | {cpu} |")
    for n in names:
        v = ro["mujoco_drag"][n]
        L.append(
            f"| MuJoCo {n}, with drag, Python loop, 1 thread | {len(ro['freqs_hz'])} | {v['lanes_per_s_1_thread']:.3g} | (table above) | |"
        )
    L.append("")
    ho = R["hopping"]
    tol = ho.get("rattlejax_tight")
    pair = lambda x, y, fmt: f"{x:{fmt}}" + ("" if y is None else f" / {y:{fmt}}")  # noqa: E731
    L.append(
        f"**Hopping** (drag, t1 = {ho['t1_s']:g} s; spin averaged over the window, rad/s; flight fraction of the "
        "window; rattlejax at rtol 1e-8"
        + (f" / {tol['rtol']:g}" if tol else "")
        + "; spin and flight of MuJoCo tuned / stiffer / damped; flights, their mean length and the highest "
        "hop (the lowest point's height) in the window, rattlejax at rtol 1e-8 and MuJoCo tuned)\n"
    )
    L.append(
        "| A | f (Hz) | mu | window (s) | spin rattlejax | spin MuJoCo | flight rattlejax | "
        "flight MuJoCo | flights rattlejax / MuJoCo | mean flight rattlejax / MuJoCo (ms) | "
        "highest hop rattlejax / MuJoCo (um) |"
    )
    L.append("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in ho["rows"]:
        rj, mj, r2 = r["rattlejax"], r["mujoco"], r.get("rattlejax_tight")
        mt = mj["tuned"]
        span = r["window_s"][1] - r["window_s"][0]
        ms = lambda frac, k: f"{1e3 * frac * span / k:.2g}" if k else "-"  # noqa: E731
        sp = " / ".join(f"{mj[n]['spin_window_mean']:.2f}" for n in mj)
        fl = " / ".join(f"{mj[n]['flight_fraction_window']:.2f}" for n in mj)
        L.append(
            f"| {r['accel_g']:g} g | {r['freq_hz']:g} | {r['mu']:g} | {r['window_s'][0]:.3g}-{r['window_s'][1]:.3g} | "
            f"{pair(rj['spin_window_mean'], r2 and r2['spin_window_mean'], '.2f')} | {sp} | "
            f"{pair(rj['flight_fraction_window'], r2 and r2['flight_fraction_window'], '.3f')} | {fl} | "
            f"{rj['flights_window']} / {mt['lift_offs_window']} | {ms(rj['flight_fraction_window'], rj['flights_window'])} / "
            f"{ms(mt['flight_fraction_window'], mt['lift_offs_window'])} | "
            f"{1e6 * rj['max_gap_window_m']:.0f} / {1e6 * mt['max_gap_window_m']:.0f} |"
        )
    L.append("")
    L.append(
        "**rattlejax's hopping runs**: spin at t1 (rad/s; a run that stopped early: where it stopped) at each "
        "tolerance, converged where both reach t1 and agree to "
        f"{CONVERGED_SPIN_REL:g}; steps (the rejected fraction of them); impacts; wall time (s), MuJoCo "
        "tuned's beside it (one lane, Python step loop)\n"
    )
    L.append(
        "| A | f (Hz) | mu | spin at t1, rtol 1e-8 | spin at t1, tighter | difference | converged | "
        "steps rtol 1e-8 | steps tighter | impacts | wall rattlejax / tighter / MuJoCo (s) |"
    )
    L.append("|---|---|---|---|---|---|---|---|---|---|---|")
    stp = lambda x: (  # noqa: E731
        f"{x['stats']['num_steps']:,} ({x['stats']['num_rejected_steps'] / max(x['stats']['num_steps'], 1):.0%})"
        + ("" if x["completed"] else f", stopped at {x['reached_s']:.3g} s ({x['stop']})")
    )
    at = lambda x: "" if x["completed"] else f" (at {x['reached_s']:.3g} s)"  # noqa: E731
    for r in ho["rows"]:
        rj, r2, c = r["rattlejax"], r.get("rattlejax_tight"), r.get("tolerance_check")
        if r2 is None or c is None:
            continue
        L.append(
            f"| {r['accel_g']:g} g | {r['freq_hz']:g} | {r['mu']:g} | {rj['spin_end']:.5g}{at(rj)} | "
            f"{r2['spin_end']:.5g}{at(r2)} | "
            f"{c['spin_end_difference']:+.2g} | {'yes' if c['converged'] else 'no'} | {stp(rj)} | {stp(r2)} | "
            f"{rj['impacts']} / {r2['impacts']} | {rj['wall_s']:.1f} / {r2['wall_s']:.1f} / "
            f"{r['mujoco']['tuned']['wall_s']:.2f} |"
        )
    L.append("")
    cr = R["contact_resolution"]
    L.append(
        f"**MuJoCo's contact phases** at {cr['accel_g']:g} g, {cr['freq_hz']:g} Hz, mu {cr['mu']:g}, "
        f"window {cr['window_s'][0]:g}-{cr['window_s'][1]:g} s, damping ratio 1\n"
    )
    L.append(
        "| time constant (s) | time step (s) | flight fraction | spin | contact phases | median contact (steps) "
        "| median flight (ms) | highest hop (um) | mean normal force while touching (M g) |"
    )
    L.append("|---|---|---|---|---|---|---|---|---|")
    for r in cr["rows"]:
        L.append(
            f"| {r['timeconst']:g} | {r['timestep']:g} | {r['flight_fraction']:.3f} | {r['spin_mean']:.2f} | "
            f"{r['contact_phases']} | {r['contact_median_steps']:g} | {r['flight_median_ms']:.2g} | "
            f"{1e6 * r['max_hop_m']:.0f} | {r['mean_normal_force_over_Mg_touching']:.1f} |"
        )
    L.append("")
    e = R["restitution"]
    L.append(
        "MuJoCo's effective restitution (flat landing, no gravity): "
        + "; ".join(f"{n}: " + ", ".join(f"{v:.3f} at {k} m/s" for k, v in d.items()) for n, d in e.items())
    )
    return "\n".join(L)


def _parts_of_old_file(R):
    """`parts` of a mujoco_contact.json written before it had one: every part by its one command."""
    return {
        part: dict(entries=list(keys), command=R.get("command"), machine=R.get("machine"), wall_s=R.get("wall_s"),
                   note="written by one command with every part; wall_s is that command's")
        for part, keys in PARTS.items()
    }  # fmt: skip


def main(argv=None):
    a = parse_args(argv)
    t_start = time.perf_counter()
    import mujoco
    import run as bench_run

    import rattlejax as rj

    log = lambda s: print(f"[{time.perf_counter() - t_start:6.1f} s] {s}", flush=True)  # noqa: E731
    body = rj.PRESETS["paper-I"]
    y0 = np.asarray(rj.upright_state(), np.float64)
    drag = rj.paper_drag("cgs")
    machine = bench_run.machine_info()
    machine["versions"]["mujoco"] = mujoco.__version__
    command = "python benchmarks/mujoco_contact.py" + (" --quick" if a.quick else "")
    command += f" --only {a.only}" if a.only else ""
    path = os.path.join(a.out, "mujoco_contact.json")
    if a.only:
        if not os.path.exists(path):
            sys.exit(f"--only {a.only} updates {path}, which does not exist: run every part first")
        with open(path) as fh:  # the other part's entries stay as they are
            R = json.load(fh)
        R.setdefault("parts", _parts_of_old_file(R))
    else:
        R = dict(parts={})
    R.update(
        command=command,
        machine=machine,
        body="paper-I",
        drag="rattlejax.paper_drag('cgs'): quadratic force and torque on body-axis components (MuJoCo: xfrc_applied)",
        contacts={k: CONTACTS[k] for k in dict.fromkeys(ROLL_CONTACTS + HOP_CONTACTS)},
        platform="platform frame: fixed plane, gravity, and -M A cos(2 pi f t) (step mean) at the centre of mass",
        parts_note="parts: for each part, the entries it wrote and the command, machine and source commit "
        "(machine.source, machine.versions.rattlejax) that produced them; command, machine and wall_s at the "
        "top level are those of the command that wrote this file last",
    )
    for part in (a.only,) if a.only else tuple(PARTS):
        t_part = time.perf_counter()
        if part == "roll":
            R["rolling"] = rolling(a, body, y0, drag, log)
        else:
            R["restitution"] = {
                n: {f"{v:g}": flat_drop_restitution(body, n, v) for v in (0.01, 0.05, 0.2)}
                for n in ("tuned", "stiffer", "damped")
            }
            log(f"MuJoCo flat-drop restitution: {R['restitution']}")
            R["hopping"] = hopping(a, body, y0, drag, log)
            R["contact_resolution"] = contact_resolution(a, body, y0, drag, log)
        R["parts"][part] = dict(
            entries=list(PARTS[part]), command=command, machine=machine, wall_s=time.perf_counter() - t_part
        )
    R["wall_s"] = time.perf_counter() - t_start
    R["machine"]["load_average_end"] = list(os.getloadavg())
    os.makedirs(a.out, exist_ok=True)
    with open(path, "w") as fh:
        json.dump(R, fh, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    print(render(R))
    log("done")


if __name__ == "__main__":
    main()
