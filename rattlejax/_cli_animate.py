"""`rattlejax animate`: a 3D animation (GIF/MP4) and film strip of one run, with its ground track."""

from __future__ import annotations

import json

import numpy as np

from ._cli_common import add_body_options, body_from_args, parse_floats


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "animate",
        help="3D animation (GIF/MP4) and film strip of a run, with its ground track",
        description=(
            "Simulate one rattleback with its full attitude and ground track (simulate_attitude) and "
            "write a 3D animation: a shaded semi-ellipsoid with a red stripe along +b1, the platform, "
            "the contact path and the body's bounding circle. SI units, Hz for frequencies."
        ),
    )
    add_body_options(p)
    g = p.add_argument_group("initial state")
    g.add_argument("--spin", type=float, default=0.0, help="initial spin w3 in rad/s (default 0; -5 gives the paper's reversal)")
    g.add_argument("--omega", metavar="W1,W2,W3", help="full initial angular velocity in rad/s (overrides --spin)")
    g.add_argument("--tilt", metavar="U1,U2", default="0.02,0.02", help="initial tilt (u1, u2) (default 0.02,0.02)")
    g.add_argument("--heading", type=float, default=0.0, help="initial heading in rad (default 0)")
    g = p.add_argument_group("platform and dissipation")
    g.add_argument("--accel", type=float, default=0.0, help="base acceleration amplitude in m/s^2 (default 0: fixed platform)")
    g.add_argument("--freq", type=float, help="base frequency in Hz (needed with --accel > 0; paper-I resonance ~19)")
    g.add_argument("--drag", choices=("none", "paper"), default="none", help="dissipation: none or the paper's drag (cgs reading)")
    g = p.add_argument_group("video")
    g.add_argument("--duration", type=float, default=3.0, help="simulated time in s (default 3)")
    g.add_argument("--fps", type=float, default=20.0, help="video frames per second (default 20)")
    g.add_argument("--slowdown", type=float, default=1.0, help="1 = real time, 2 = half speed, 0.5 = double (default 1)")
    g.add_argument("--max-frames", type=int, default=600, help="refuse videos with more frames (default 600)")
    g.add_argument("--dense", type=int, default=4, help="save points per frame for the contact path (default 4)")
    g.add_argument("--dpi", type=float, default=60, help="resolution (default 60)")
    g.add_argument("--size", metavar="W,H", default="4,3.2", help="figure size in inches (default 4,3.2)")
    g.add_argument("--output", "-o", default="rattleback.gif", help="output .gif or .mp4 (mp4 needs ffmpeg)")
    g.add_argument("--film-strip", metavar="PNG", help="also write a multi-panel film strip image")
    g.add_argument("--panels", type=int, default=7, help="snapshots in the film strip (default 7)")
    g.add_argument("--json", metavar="FILE", help="write the ground-track report as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    import os

    from ._animate import animate, film_strip, frame_times
    from ._attitude import ground_track_report, simulate_attitude
    from ._dissipation import paper_drag
    from ._dynamics import Model
    from ._excitation import Sinusoid
    from ._simulate import upright_state

    body = body_from_args(args)
    omega = parse_floats(args.omega, "--omega", 3, "rad/s") if args.omega else [0.0, 0.0, args.spin]
    tilt = parse_floats(args.tilt, "--tilt", 2, "(unit-vector components)")
    size = parse_floats(args.size, "--size", 2, "inches")
    if not (np.isfinite(args.duration) and args.duration > 0):
        raise ValueError(f"--duration must be > 0 s, got {args.duration!r}")
    if not (np.isfinite(args.accel) and args.accel >= 0):
        raise ValueError(f"--accel must be >= 0 m/s^2, got {args.accel!r}")
    if args.accel > 0 and (args.freq is None or not (np.isfinite(args.freq) and args.freq > 0)):
        raise ValueError(f"--freq must be > 0 Hz when --accel > 0, got {args.freq!r}")
    if args.dense < 1:
        raise ValueError(f"--dense must be >= 1, got {args.dense!r}")
    if args.panels < 1:
        raise ValueError(f"--panels must be >= 1, got {args.panels!r}")
    if os.path.splitext(args.output)[1].lower() not in (".gif", ".mp4"):
        raise ValueError(f"--output must end in .gif or .mp4, got {args.output!r}")
    times = frame_times(0.0, args.duration, args.fps, args.slowdown)
    if len(times) > args.max_frames:
        raise ValueError(
            f"{len(times)} frames ({args.duration} s at {args.fps} fps, slowdown {args.slowdown}) exceed "
            f"--max-frames {args.max_frames}; shorten --duration, lower --fps or --slowdown, or raise --max-frames"
        )
    base = Sinusoid(args.accel, args.freq) if args.accel > 0 else None
    drag = paper_drag("cgs") if args.drag == "paper" else None
    model = Model(body, base, drag)
    y0 = upright_state(tilt, omega)
    n_save = max(2, (len(times) - 1) * args.dense + 1)
    t_end = float(times[-1]) if len(times) > 1 else args.duration
    sol = simulate_attitude(model, y0, t_end, heading0=args.heading, n_save=n_save)
    out = animate(sol, body, args.output, fps=args.fps, slowdown=args.slowdown, dpi=args.dpi, size=tuple(size))
    rep = ground_track_report(sol, body)
    print(f"wrote {out['path']}: {out['n_frames']} frames, {out['video_duration']:.1f} s of video for {t_end:.2f} s simulated")
    if args.film_strip:
        fs = film_strip(sol, body, args.film_strip, n_panels=args.panels)
        print(f"wrote {fs['path']}: film strip at t = {', '.join(f'{t:.2f}' for t in fs['times'])} s")
    print(f"final spin n = {rep['final_spin']:+.3f} rad/s; spin angle {rep['spin_angle']:+.2f} rad; "
          f"heading change {rep['heading_change']:+.2f} rad")
    print(f"ground track (about the initial contact point): contact point within {1e3 * rep['contact_radius']:.2f} mm, "
          f"centre of mass within {1e3 * rep['com_radius']:.2f} mm, whole body within {1e3 * rep['footprint_radius']:.2f} mm; "
          f"contact path length {1e3 * rep['path_length']:.1f} mm")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({k: v for k, v in rep.items()}, f, indent=2)
    return 0
