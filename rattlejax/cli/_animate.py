"""`rattlejax animate`: a 3D animation (GIF/MP4) and film strip of one run, with its ground track."""

from __future__ import annotations

import json
import math
import os

import rattlejax as rj

from . import _common as c
from ._simulate import add_platform_options, base_from_args, check_platform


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
    c.add_body_options(p)
    g = p.add_argument_group("initial state")
    c.add_state_options(g)
    g.add_argument("--heading", type=float, default=0.0, help="initial heading in rad (default %(default)s)")
    g = p.add_argument_group("platform and dissipation")
    add_platform_options(g)
    g = p.add_argument_group("video")
    g.add_argument("--t1", type=float, default=3.0, help="simulated time in s (default %(default)s)")
    c.deprecated_alias(g, "--duration", new="--t1", dest="t1", type=float)
    g.add_argument("--fps", type=float, default=20.0, help="video frames per second (default %(default)s)")
    g.add_argument(
        "--slowdown", type=float, default=1.0, help="1 = real time, 2 = half speed, 0.5 = double (default %(default)s)"
    )
    g.add_argument("--max-frames", type=int, default=600, help="refuse videos with more frames (default %(default)s)")
    g.add_argument(
        "--dense", type=int, default=4, help="save points per frame for the contact path (default %(default)s)"
    )
    g.add_argument("--dpi", type=float, default=60, help="resolution in dots per inch (default %(default)s)")
    g.add_argument("--size", metavar="W,H", default="4,3.2", help="figure size in inches (default %(default)s)")
    c.add_out_option(g, "video file: .gif or .mp4 (mp4 needs ffmpeg)", "out/animate-<hash of the arguments>.gif")
    c.deprecated_alias(g, "-o", "--output", new="--out", dest="out")
    g.add_argument("--film-strip", metavar="PNG", help="also write a multi-panel film strip image")
    g.add_argument("--panels", type=int, default=7, help="snapshots in the film strip (default %(default)s)")
    c.add_json_option(p)
    p.set_defaults(func=run)


def run(args) -> int:
    c.check_body_args(args)
    tilt, omega = c.state_from_args(args)
    size = c.parse_floats(args.size, "--size", 2, "inches")
    c.positive(args.t1, "--t1", "s")
    check_platform(args)
    c.positive(args.fps, "--fps", "frames/s")
    c.positive(args.slowdown, "--slowdown")
    c.require(args.dense >= 1, f"--dense must be >= 1, got {args.dense!r}")
    c.require(args.panels >= 1, f"--panels must be >= 1, got {args.panels!r}")
    out = c.out_path("animate", args, (".gif", ".mp4"))
    if args.film_strip:
        c.require(args.film_strip.lower().endswith(".png"), f"--film-strip must end in .png, got {args.film_strip!r}")
    times = rj.frame_times(0.0, args.t1, args.fps, args.slowdown)
    if len(times) > args.max_frames:
        raise ValueError(
            f"{len(times)} frames ({args.t1} s at {args.fps} fps, slowdown {args.slowdown}) exceed "
            f"--max-frames {args.max_frames}; shorten --t1, lower --fps or --slowdown, or raise --max-frames"
        )
    body = c.body_from_args(args)
    model = rj.Model(body, base_from_args(args), c.drag_from_args(args))
    y0 = rj.upright_state(tilt, omega)
    n_save = max(2, (len(times) - 1) * args.dense + 1)
    t_end = float(times[-1]) if len(times) > 1 else args.t1
    sol = rj.simulate_attitude(model, y0, t_end, heading0=args.heading, n_save=n_save)
    c.make_parent(out)
    video = rj.animate(sol, body, out, fps=args.fps, slowdown=args.slowdown, dpi=args.dpi, size=tuple(size))
    rep = rj.ground_track_report(sol, body)
    c.say(
        args,
        f"wrote {video['path']}: {video['n_frames']} frames, {video['video_duration']:.1f} s of video "
        f"for {t_end:.2f} s simulated ({c.body_label(args)})",
    )
    if args.film_strip:
        c.make_parent(args.film_strip)
        fs = rj.film_strip(sol, body, args.film_strip, n_panels=args.panels)
        c.say(args, f"wrote {fs['path']}: film strip at t = {', '.join(f'{t:.2f}' for t in fs['times'])} s")
    if args.json:
        report = {
            k: (c.finite_or_none(v) if isinstance(v, float) and not math.isfinite(v) else v) for k, v in rep.items()
        }
        report.update(video=os.fspath(video["path"]), body_label=c.body_label(args))
        print(json.dumps(report, indent=2, default=float))
        return 0
    print(
        f"final spin n = {rep['final_spin']:+.3f} rad/s; spin angle {rep['spin_angle']:+.2f} rad; "
        f"heading change {rep['heading_change']:+.2f} rad"
    )
    print(
        f"ground track (about the initial contact point): contact point within {1e3 * rep['contact_radius']:.2f} mm, "
        f"centre of mass within {1e3 * rep['com_radius']:.2f} mm, whole body within "
        f"{1e3 * rep['footprint_radius']:.2f} mm; contact path length {1e3 * rep['path_length']:.1f} mm"
    )
    return 0
