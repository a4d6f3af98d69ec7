"""The grammar every subcommand shares: body, platform, drag, outputs, and their checks.

Nothing here imports jax at module level: building the parser and rejecting bad
arguments must stay fast. Library calls go through `import rattlejax as rj` (public
names only), which loads jax on first use.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import math
import os
import re
import sys
import time

import rattlejax as rj

# The names of `rattlejax.PRESETS`, listed here so that `--help` does not build the bodies
# (a test checks that the two agree).
PRESET_NAMES = ("paper-I", "paper-I-table", "paper-II")
DEFAULT_PRESET = "paper-I"
DRAG_CHOICES = ("none", "cgs", "mixed", "si")
DEFAULT_ACCEL = 3.0  # m/s^2, the paper's platform
DEFAULT_FREQ = 19.0  # Hz, near paper-I's spin resonance
DEFAULT_TILT = "0.02,0.02"  # the paper's initial u1, u2
OUT_DIR = "out"


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, `rattlejax: error: ...`, and that reads a
    negative number in any notation (`-2e-3`, `-5E-1`, `-.5`, `-63.2,7.24`) as a value, not as
    an option (argparse's own rule knows only `-2` and `-0.5`; no rattlejax option starts with a
    digit or a dot)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?(,.*)?$")

    def error(self, message):  # noqa: D102 - argparse's hook
        where = f" (see `{self.prog} --help`)"
        self.exit(2, f"rattlejax: error: {message}{where}\n")


def deprecation(old: str, new: str) -> None:
    """The one-line note an old spelling prints on stderr (the command goes on)."""
    print(f"rattlejax: warning: {old} is deprecated; use {new}", file=sys.stderr)


class _Deprecated(argparse.Action):
    """A hidden old spelling of an option: works, and says which spelling replaces it."""

    def __init__(self, option_strings, dest, new: str = "", **kw):
        self.new = new
        super().__init__(option_strings, dest, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        deprecation(str(option_string), self.new)
        setattr(namespace, self.dest, values)


def deprecated_alias(p, *flags: str, new: str, dest: str, **kw) -> None:
    """Accept `flags` as a hidden, deprecated spelling of the option `new` (same `dest`, so
    the same value): it prints one line on stderr naming `new`, and `--help` does not show it."""
    p.add_argument(
        *flags, dest=dest, action=_Deprecated, new=new, default=argparse.SUPPRESS, help=argparse.SUPPRESS, **kw
    )


# ---------------------------------------------------------------- parsing values


def parse_floats(text, name: str, n: int | None = None, unit: str = "") -> list[float]:
    """Parse a comma-separated list of finite numbers given to option `name`.

    **Raises:**

    `ValueError` naming the option, its expected count and unit, if `text` is not `n`
    (any number when `n` is None) finite comma-separated numbers.
    """
    what = f"{n} " if n is not None else ""
    unit = f" in {unit}" if unit else ""
    try:
        vals = [float(x) for x in str(text).split(",")]
    except ValueError:
        vals = None
    if vals is None or (n is not None and len(vals) != n) or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"{name} must be {what}finite comma-separated numbers{unit}, got {text!r}")
    return vals


def require(ok: bool, message: str) -> None:
    """Raise `ValueError(message)` unless `ok`."""
    if not ok:
        raise ValueError(message)


def positive(value, name: str, unit: str = "") -> None:
    require(
        value is not None and math.isfinite(value) and value > 0,
        f"{name} must be > 0 {unit}".rstrip() + f", got {value!r}",
    )


def at_least(value, low, name: str) -> None:
    require(value >= low, f"{name} must be >= {low}, got {value!r}")


# ---------------------------------------------------------------- the body


def add_body_options(p: argparse.ArgumentParser) -> None:
    """Add --preset / --body / explicit geometry options to a subparser."""
    g = p.add_argument_group("body (a preset, a JSON file, or explicit solid-ellipsoid parameters)")
    g.add_argument(
        "--preset", default=DEFAULT_PRESET, help=f"named body: {', '.join(PRESET_NAMES)} (default %(default)s)"
    )
    g.add_argument(
        "--body",
        metavar="JSON",
        help="body JSON file, as written by `rattlejax design`, `rattlejax identify --out` or "
        "rattlejax.save_body (overrides --preset)",
    )
    g.add_argument("--mass", type=float, help="mass M in kg (solid ellipsoid; overrides the preset's)")
    g.add_argument("--semi-axes", metavar="A1,A2,A3", help="semi-axes in m, e.g. 0.047,0.0104,0.00997")
    g.add_argument("--delta", type=float, help="inertia-axis angle delta in rad")
    g.add_argument(
        "--com-offset", type=float, help="centre-of-mass offset in m below the geometric centre (the paper's h)"
    )


def check_body_args(args) -> None:
    """Reject a bad --preset or --semi-axes before anything is imported."""
    if not getattr(args, "body", None):
        require(
            args.preset in PRESET_NAMES,
            f"unknown preset {args.preset!r}; valid presets: {', '.join(sorted(PRESET_NAMES))}",
        )
    if getattr(args, "semi_axes", None) is not None:
        parse_floats(args.semi_axes, "--semi-axes", 3, "m")


def _explicit(args) -> list[str]:
    return [
        f"--{k.replace('_', '-')}"
        for k in ("mass", "semi_axes", "delta", "com_offset")
        if getattr(args, k, None) is not None
    ]


def body_label(args) -> str:
    """What to call the body in titles and file attributes: the preset or file name it came from."""
    base = os.path.basename(args.body) if getattr(args, "body", None) else args.preset
    changed = _explicit(args)
    return f"{base} with {' '.join(changed)}" if changed else base


def body_from_args(args):
    """Build the body named by the options of `add_body_options`."""
    check_body_args(args)
    body = rj.load_body(args.body) if args.body else rj.get_preset(args.preset)
    if _explicit(args):
        mass = float(body.mass) if args.mass is None else args.mass
        axes = (
            parse_floats(args.semi_axes, "--semi-axes", 3, "m")
            if args.semi_axes is not None
            else [float(x) for x in body.semi_axes]
        )
        delta = float(body.delta) if args.delta is None else args.delta
        h = float(body.com_offset) if args.com_offset is None else args.com_offset
        body = rj.Rattleback.solid_ellipsoid(mass, axes, delta, h)
    return body


# ---------------------------------------------------------------- platform, state, drag


def _drag_choice(text: str) -> str:
    if text == "paper":  # the old spelling of `rattlejax animate`
        deprecation("--drag paper", "--drag cgs")
        return "cgs"
    if text not in DRAG_CHOICES:
        raise argparse.ArgumentTypeError(f"invalid choice {text!r} (choose from {', '.join(DRAG_CHOICES)})")
    return text


def add_drag_option(g) -> None:
    g.add_argument(
        "--drag",
        type=_drag_choice,
        default="none",
        metavar="{" + ",".join(DRAG_CHOICES) + "}",
        help="the paper's quadratic drag (rattlejax.paper_drag): none (conservative), its table read "
        "in cgs units (cgs), linear part SI + angular part cgs (mixed), or literally in SI (si); "
        "default %(default)s (see docs/paper_errata.md)",
    )


def drag_from_args(args):
    return None if args.drag == "none" else rj.paper_drag(args.drag)


def add_accel_option(g, *, many: bool = False) -> None:
    kind = str if many else float
    extra = " (comma list for a map)" if many else ""
    g.add_argument(
        "--accel",
        type=kind,
        default=kind(DEFAULT_ACCEL) if many else DEFAULT_ACCEL,
        help=f"platform acceleration amplitude A in m/s^2, below g{extra} (default %(default)s, the "
        "paper's; 0 = fixed platform)",
    )


def add_freq_option(g, *, many: bool = False) -> None:
    kind = str if many else float
    extra = " (comma list for a map)" if many else ""
    g.add_argument(
        "--freq",
        type=kind,
        default=kind(DEFAULT_FREQ) if many else DEFAULT_FREQ,
        help=f"platform frequency f in Hz{extra} (default %(default)s)",
    )


def add_n_freq_option(p, default: int) -> None:
    p.add_argument(
        "--n-freq",
        dest="n_freq",
        type=int,
        default=default,
        help="number of frequencies, evenly spaced over [--fmin, --fmax] (default %(default)s)",
    )
    deprecated_alias(p, "--nfreq", new="--n-freq", dest="n_freq", type=int)


def add_state_options(g) -> None:
    g.add_argument(
        "--spin",
        type=float,
        metavar="N",
        default=0.0,
        help="initial w3 in rad/s (positive = preferred direction of the presets; default %(default)s)",
    )
    g.add_argument("--omega", metavar="W1,W2,W3", help="full initial angular velocity in rad/s (overrides --spin)")
    add_tilt_option(g)


def add_tilt_option(g) -> None:
    """`--tilt U1,U2`: the initial tilt, the same option wherever a run starts from rest."""
    g.add_argument(
        "--tilt",
        metavar="U1,U2",
        default=DEFAULT_TILT,
        help="initial horizontal components u1,u2 of the vertical in body axes, dimensionless "
        "(default the paper's %(default)s)",
    )


def parse_tilt(args) -> list[float]:
    """The two numbers of --tilt, checked."""
    return parse_floats(args.tilt, "--tilt", 2, "(u1,u2: components of the vertical, dimensionless)")


def add_displacement_option(g) -> None:
    """`--displacement D`: the platform's amplitude as a displacement instead of --accel."""
    g.add_argument(
        "--displacement",
        type=float,
        help="platform displacement amplitude in m (instead of --accel: A = d (2 pi f)^2)",
    )


def add_load_bounds_option(g, what: str) -> None:
    """`--load-bounds LO,HI` (N m s): the load range that `harvest` and `design` search."""
    g.add_argument(
        "--load-bounds",
        dest="load_bounds",
        metavar="LO,HI",
        default="1e-9,1e-4",
        help=f"{what}: load coefficients lo,hi in N m s (default %(default)s)",
    )


def add_vibration_options(g, *, deprecated_csv: bool = False) -> None:
    """`--vibration CSV` (a measured platform acceleration) with its column names and
    `--periodic`: the same options in every command that takes a record."""
    g.add_argument(
        "--vibration",
        metavar="CSV",
        help="measured platform acceleration: a CSV file with time (s) and acceleration (m/s^2) columns",
    )
    if deprecated_csv:
        deprecated_alias(g, "--csv", new="--vibration", dest="vibration")
    g.add_argument("--periodic", action="store_true", help="--vibration: repeat the record (else rest after its end)")
    g.add_argument("--time-column", default="time", help="--vibration: name of the time column (default %(default)s)")
    g.add_argument(
        "--accel-column", default="accel", help="--vibration: name of the acceleration column (default %(default)s)"
    )


def vibration_from_args(args):
    """The `RecordedAccel` of --vibration, or None."""
    if not args.vibration:
        return None
    try:
        return rj.RecordedAccel.from_csv(
            args.vibration, time_column=args.time_column, accel_column=args.accel_column, periodic=args.periodic
        )
    except UnicodeDecodeError:
        raise ValueError(f"--vibration {args.vibration!r} is not a text CSV file") from None


# Body parameter names: the library's (`com_offset`); `h`, the paper's symbol, is an old spelling.
_OLD_PARAM_NAMES = {"h": "com_offset"}


def parameter_names(text: str | None, option: str) -> str | None:
    """A comma list of body parameter names (`--free`), with the old spelling `h` read as
    `com_offset` (and a deprecation note)."""
    if text is None:
        return None
    names = [s.strip() for s in text.split(",")]
    for k, n in enumerate(names):
        if n in _OLD_PARAM_NAMES:
            deprecation(f"{option} {n}", f"{option} {_OLD_PARAM_NAMES[n]}")
            names[k] = _OLD_PARAM_NAMES[n]
    return ",".join(names)


def parameter_values(values: dict, option: str) -> dict:
    """`{name: value}` (`--tolerances`), with the old name `h` read as `com_offset`."""
    out = {}
    for n, v in values.items():
        if n in _OLD_PARAM_NAMES:
            deprecation(f"{option} {n}=...", f"{option} {_OLD_PARAM_NAMES[n]}=...")
            n = _OLD_PARAM_NAMES[n]
        out[n] = v
    return out


def public_parameter_names(names) -> list[str]:
    """Names as the command line writes them: `com_offset`, never the design module's `h`."""
    return [_OLD_PARAM_NAMES.get(str(n), str(n)) for n in names]


def state_from_args(args) -> tuple[list[float], list[float]]:
    """(tilt, omega) from --tilt / --omega / --spin, checked."""
    omega = parse_floats(args.omega, "--omega", 3, "rad/s") if args.omega else [0.0, 0.0, args.spin]
    require(math.isfinite(omega[2]), f"--spin must be finite (rad/s), got {args.spin!r}")
    return parse_tilt(args), omega


# ---------------------------------------------------------------- outputs


def add_out_option(p, what: str, default: str | None) -> None:
    """`--out PATH`: the one file a command writes, its extension choosing the format."""
    if default:
        what += f" (default {default})"
    p.add_argument("--out", metavar="PATH", help=what)


def add_json_option(p) -> None:
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout (instead of text)")


# Options that change where or how results are shown, not what they are.
_NOT_RESULT = {"out", "plot", "film_strip", "json", "quiet", "no_resume", "debug", "func", "command"}
# Options naming input files: their content, not their name, enters the default output name.
_INPUT_FILES = ("body", "bank", "vibration", "motion")


def default_out(command: str, args, ext: str) -> str:
    """`out/<command>-<hash of the arguments>.<ext>`: two runs with other arguments never share a file."""
    d = {k: v for k, v in sorted(vars(args).items()) if k not in _NOT_RESULT}
    for k in _INPUT_FILES:
        path = d.get(k)
        if path and os.path.isfile(path):
            with open(path, "rb") as f:
                d[k] = hashlib.sha256(f.read()).hexdigest()
    h = hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:10]
    return os.path.join(OUT_DIR, f"{command}-{h}{ext}")


def out_path(command: str, args, exts: tuple[str, ...]) -> str:
    """The --out file (or the derived default, with the first extension), checked and its folder made."""
    path = args.out or default_out(command, args, exts[0])
    ext = os.path.splitext(path)[1].lower()
    require(ext in exts, f"--out must end in {' or '.join(exts)}, got {path!r}")
    check_writable(path)
    return path


def check_writable(path: str) -> None:
    """Refuse, before any work, a path whose nearest existing ancestor is a file, or that is a
    folder, or where the folder that would hold it cannot be written (read-only, /proc)."""
    require(not os.path.isdir(path), f"cannot write {path!r}: it is a folder; give a file name")
    parent = os.path.dirname(os.path.abspath(path))
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    require(os.path.isdir(parent), f"cannot write {path!r}: {parent!r} is a file, not a folder")
    require(
        os.access(parent, os.W_OK | os.X_OK),
        f"cannot write {path!r}: the folder {parent!r} is not writable (permission denied)",
    )
    if os.path.realpath(parent).startswith(("/proc", "/sys")):
        raise ValueError(f"cannot write {path!r}: {parent!r} is a kernel interface, not a folder for files")


def make_parent(path: str) -> None:
    parent = os.path.dirname(path)
    if parent:
        if os.path.exists(parent) and not os.path.isdir(parent):
            raise ValueError(f"cannot write {path!r}: {parent!r} is a file, not a folder")
        os.makedirs(parent, exist_ok=True)


def add_quiet_option(p) -> None:
    """`--quiet`: no phase messages or progress bars (on stderr; results are unchanged)."""
    p.add_argument("--quiet", action="store_true", help="no phase messages or progress bars on stderr")


@contextlib.contextmanager
def phase(args, text: str):
    """A sign of life on stderr around a step that may take a while: `rattlejax: TEXT ...`
    before it, `done in S s` after it (nothing with --quiet)."""
    quiet = getattr(args, "quiet", False)
    if not quiet:
        print(f"rattlejax: {text} ...", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    yield
    if not quiet:
        print(f"rattlejax: {text}: done in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)


class _Emit:
    """The result a command hands to `json_output` (`emit(dict)`)."""

    def __init__(self):
        self.result = None

    def __call__(self, result: dict) -> None:
        self.result = result


@contextlib.contextmanager
def json_output(args):
    """With --json: everything the block prints goes to stderr, and the dict passed to the
    yielded `emit` is printed as JSON on stdout at the end. Without: nothing changes."""
    emit = _Emit()
    if not getattr(args, "json", False):
        yield emit
        return
    with contextlib.redirect_stdout(sys.stderr):
        yield emit
    if emit.result is not None:
        print(json.dumps(emit.result, indent=2, default=_json_default))


def _json_default(x):
    import numpy as np

    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def json_list(values) -> list:
    """Floats for JSON, None where not finite (JSON has no NaN)."""
    import numpy as np

    return [finite_or_none(v) for v in np.asarray(values, np.float64).ravel()]


def say(args, text: str) -> None:
    """Human-readable progress: stdout, or stderr when stdout carries --json."""
    print(text, file=sys.stderr if getattr(args, "json", False) else sys.stdout)


def one_line(e) -> str:
    """An exception or a text as one line."""
    return " ".join(s.strip() for s in str(e).splitlines() if s.strip()) or type(e).__name__


def finite_or_none(x):
    x = float(x)
    return x if math.isfinite(x) else None
