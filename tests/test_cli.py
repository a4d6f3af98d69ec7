"""The command line (rattlejax/cli/): one grammar, one-line errors, no jax for --help, tiny end-to-end runs."""

import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr

import rattlejax as rj
from rattlejax.cli import _common, build_parser, main

COMMANDS = ("simulate", "demo", "modes", "identify", "sweep", "plot", "design", "harvest", "sensor", "animate")
# --drag cgs here and --drag si for the all-failed sweep: the same compiled lanes
TINY_SWEEP = ["sweep", "--t1", "0.2", "--n-freq", "2", "--fmin", "10", "--fmax", "20", "--quiet", "--drag", "cgs"]


def _one_line_error(capsys, match=""):
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("rattlejax: error: "), err
    assert match in lines[0], err
    return lines[0]


def _subcommands():
    p = build_parser()
    sub = next(a for a in p._actions if a.dest == "command")
    return sub.choices


# ---------------------------------------------------------------- start-up without jax


def test_help_and_argument_errors_import_no_jax():
    """`--help` and argument errors stay at about 0.2 s: no jax, and no xarray either (a
    dataset command runs `lean_xarray` only once xarray is imported: an eager call made
    `sweep --n-freq 0` take 1.0 s instead of 0.28 s)."""
    code = (
        "import sys\n"
        "from rattlejax.cli import main\n"
        f"codes = [main([c, '--help']) for c in {COMMANDS!r}] + [main(['--help'])]\n"
        "codes += [main(['sweep', '--n-freq', '0']), main(['sweep', '--bogus']), main(['simulate', '--preset', 'x']),\n"
        "          main(['animate', '--out', 'x.avi']), main(['plot', 'x.png', '--out', 'x.txt'])]\n"
        "print(codes, sorted(m for m in sys.modules if m.split('.')[0] in ('jax', 'jaxlib', 'diffrax', 'equinox', 'xarray')))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().endswith("[0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 2, 2, 2, 2, 2] []"), r.stdout[-300:]


def test_console_entry_point_runs():
    r = subprocess.run([sys.executable, "-m", "rattlejax", "--version"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.startswith("rattlejax ")


@pytest.mark.parametrize("thread", [False, True])
def test_console_exit_runs_the_exit_handlers_and_keeps_the_output(thread):
    """The entry point leaves with `os._exit` after a command that loaded JAX: the exit
    handlers still run, the output is complete, the status is kept. A non-daemon thread
    still alive makes it exit normally, so that the thread can finish."""
    code = (
        "import atexit, sys, threading\n"
        "atexit.register(lambda: print('handler ran', flush=True))\n"
        "if sys.argv[1] == 'thread':  # finishes only once the main thread has ended\n"
        "    threading.Thread(target=lambda: (threading.main_thread().join(), print('thread done'))).start()\n"
        "sys.argv[1:] = sys.argv[2:]\n"
        "from rattlejax.cli import console_main\n"
        "console_main()\n"
    )
    arg = "thread" if thread else "plain"
    r = subprocess.run(
        [sys.executable, "-c", code, arg, "modes", "--json"], capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr
    out, _, tail = r.stdout.rpartition("}\n")
    assert json.loads(out + "}")["unstable"] is False
    assert tail == ("thread done\nhandler ran\n" if thread else "handler ran\n")
    r = subprocess.run([sys.executable, "-c", code, arg, "modes", "--spin", "nan"], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.startswith("rattlejax: error: --spin must be finite"), r.stderr


def test_preset_names_listed_without_jax_are_the_presets():
    assert _common.PRESET_NAMES == tuple(rj.PRESETS)


# ---------------------------------------------------------------- one grammar


def test_one_grammar_across_subcommands(capsys):
    subs = _subcommands()
    assert tuple(subs) == COMMANDS
    for name, p in subs.items():
        opts = {s: a for a in p._actions for s in a.option_strings}
        visible = {s for s, a in opts.items() if a.help != "==SUPPRESS=="}
        assert "--out" in visible, name
        assert not {"-o", "--output", "--nfreq", "--nparam", "--save-bank", "--duration"} & visible, name
        if "--json" in opts:
            assert opts["--json"].nargs == 0, name  # a flag: JSON on stdout
        if "--accel" in opts:
            assert float(opts["--accel"].default) == 3.0, name
        if "--freq" in opts:
            assert float(opts["--freq"].default) == 19.0, name
        if "--drag" in opts:
            assert opts["--drag"].default == "none", name
            for choice in ("none", "cgs", "mixed", "si"):
                assert p.parse_args(["--drag", choice]).drag == choice, name
        if "--fmin" in opts:
            assert "--n-freq" in visible, name
    # the old spellings still parse, say which one replaces them, and mean the same
    parser = build_parser()
    assert parser.parse_args(["sweep", "--nfreq", "5"]).n_freq == 5
    assert parser.parse_args(["sweep", "--nparam", "3"]).n_param == 3
    a = parser.parse_args(["animate", "-o", "v.gif", "--duration", "2", "--drag", "paper"])
    assert (a.out, a.t1, a.drag) == ("v.gif", 2.0, "cgs")
    err = capsys.readouterr().err
    assert "use --n-freq" in err and "use --out" in err and "use --t1" in err and "use --drag cgs" in err


def _options(p):
    """(visible flag -> action, hidden old spelling -> action) of one subcommand."""
    visible, old = {}, {}
    for a in p._actions:
        for s in a.option_strings:
            if isinstance(a, _common._Deprecated):
                old[s] = a
            elif a.help != "==SUPPRESS==":
                visible[s] = a
    return visible, old


# The one spelling of each concept that several commands share (docs/cli.md), by what its
# help says: an option whose help reads like this must have this name.
_CONCEPTS = [
    (r"CSV file with time \(s\) and acceleration", "--vibration"),
    (r"load coefficients lo,hi in N m s", "--load-bounds"),
    (r"Dask cluster", "--dask-workers"),
    (r"number of rattlebacks", "--n-bodies"),
    (r"components u1,u2 of the vertical", "--tilt"),
    (r"centre-of-mass offset", "--com-offset"),
    (r"^number of frequencies", "--n-freq"),
    (r"phase messages or progress bars", "--quiet"),
]


def test_one_spelling_per_concept_and_old_spellings_hidden():
    """Across commands, one visible name per option and one option per name, with the same
    metavar; each concept of `_CONCEPTS` under its one name; every old spelling hidden,
    stored where its replacement is, nowhere the primary name of what it meant (sensor's old
    --method is the bank design; sweep's --method, the integration method, is another
    option), and listed in docs/cli.md."""
    subs = _subcommands()
    dests, flags, metavars, olds, offenders = {}, {}, {}, {}, []
    for name, p in subs.items():
        visible, old = _options(p)
        for s, a in old.items():
            olds.setdefault(s, set()).add(a.dest)
        for s, a in visible.items():
            flags.setdefault(s, set()).add(a.dest)
            dests.setdefault(a.dest, set()).add(tuple(a.option_strings))
            if not (s == "--out" and name == "demo"):  # the one --out that is a folder
                metavars.setdefault(s, set()).add(a.metavar)
            for pattern, want in _CONCEPTS:
                if re.search(pattern, a.help or "") and want not in a.option_strings:
                    offenders.append(f"{name} {s}: reads like {want}")
        for s, a in old.items():
            new = a.new.split()[0]
            if new not in visible or visible[new].dest != a.dest:
                offenders.append(f"{name} {s}: its replacement {new} is not an option storing {a.dest!r}")
    offenders += [f"{s} means {d}" for s, d in flags.items() if len(d) > 1]
    offenders += [f"{d} is spelled {sorted(f)}" for d, f in dests.items() if len(f) > 1]
    offenders += [f"{s} has metavars {m}" for s, m in metavars.items() if len(m) > 1]
    offenders += [f"{s} is deprecated and a primary name" for s, d in olds.items() if d & flags.get(s, set())]
    assert not offenders, offenders
    assert {"-K", "--K", "--csv", "--bounds", "--workers", "--nfreq", "--nparam", "--duration"} <= set(olds)
    page = (pathlib.Path(__file__).parent.parent / "docs" / "cli.md").read_text()
    table = page[page.index("## Old spellings") :]
    assert not [s for s in olds if f"`{s}" not in table], "old spellings missing from docs/cli.md"


@pytest.mark.parametrize(
    "old, new, dest",
    [
        (["sensor", "-K", "4"], ["sensor", "--n-bodies", "4"], "n_bodies"),
        (["sensor", "--K", "4"], ["sensor", "--n-bodies", "4"], "n_bodies"),
        (["sensor", "--csv", "r.csv"], ["sensor", "--vibration", "r.csv"], "vibration"),
        (["harvest", "--bounds", "1e-8,1e-5"], ["harvest", "--load-bounds", "1e-8,1e-5"], "load_bounds"),
        (["sweep", "--workers", "3"], ["sweep", "--dask-workers", "3"], "dask_workers"),
        (["sweep", "--nfreq", "3"], ["sweep", "--n-freq", "3"], "n_freq"),
    ],
)
def test_old_spellings_work_and_say_so(old, new, dest, capsys):
    """An old spelling stores what the new one does, and prints one line on stderr naming it;
    the new one prints nothing."""
    parser = build_parser()
    want = getattr(parser.parse_args(new), dest)
    assert capsys.readouterr().err == ""
    assert getattr(parser.parse_args(old), dest) == want
    assert capsys.readouterr().err == f"rattlejax: warning: {old[1]} is deprecated; use {new[1]}\n"


def test_old_sensor_waveform_csv(capsys):
    """`sensor --waveform csv --csv FILE` still reads the record FILE; `--vibration FILE`
    alone is the new spelling, and a synthetic --waveform beside a record is refused."""
    from rattlejax.cli._sensor import _waveform

    parser = build_parser()
    args = parser.parse_args(["sensor", "--waveform", "csv", "--csv", "r.csv"])
    assert (_waveform(args), args.vibration) == ("csv", "r.csv")
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "rattlejax: warning: --waveform csv is deprecated; use --vibration CSV alone",
        "rattlejax: warning: --csv is deprecated; use --vibration",
    ]
    assert _waveform(parser.parse_args(["sensor", "--vibration", "r.csv"])) == "csv"
    assert _waveform(parser.parse_args(["sensor"])) == "sine"
    with pytest.raises(ValueError, match="--vibration replaces --waveform"):
        _waveform(parser.parse_args(["sensor", "--vibration", "r.csv", "--waveform", "sine"]))


def test_old_body_parameter_name_h_is_com_offset(capsys):
    """`design --free ...,h` (the paper's symbol) still works, as `com_offset`."""
    assert _common.parameter_names("a1,h,delta", "--free") == "a1,com_offset,delta"
    assert _common.parameter_values({"h": 1e-4}, "--tolerances") == {"com_offset": 1e-4}
    assert _common.public_parameter_names(("a1", "h")) == ["a1", "com_offset"]
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "rattlejax: warning: --free h is deprecated; use --free com_offset",
        "rattlejax: warning: --tolerances h=... is deprecated; use --tolerances com_offset=...",
    ]


def test_default_out_names_follow_the_arguments(tmp_path):
    parser = build_parser()

    def name(*argv):
        return _common.default_out("sweep", parser.parse_args(["sweep", *argv]), ".nc")

    assert name("--n-freq", "2") == name("--n-freq", "2", "--quiet", "--no-resume")  # display options do not count
    assert len({name(), name("--n-freq", "2"), name("--accel", "2"), name("--drag", "cgs")}) == 4
    assert name().startswith(os.path.join("out", "sweep-")) and name().endswith(".nc")
    # a body file enters by its content, not its name
    f = tmp_path / "b.json"
    rj.save_body(rj.PRESETS["paper-I"], f)
    first = name("--body", str(f))
    rj.save_body(rj.PRESETS["paper-II"], f)
    assert name("--body", str(f)) != first


# ---------------------------------------------------------------- simulate and demo


def test_simulate_writes_the_format_of_its_extension(tmp_path, capsys):
    f = 19.0
    body_file = rj.save_body(rj.PRESETS["paper-I"], tmp_path / "my-body.json")
    nc, csv, png = tmp_path / "run.nc", tmp_path / "run.csv", tmp_path / "run.png"
    common = [
        "simulate",
        "--displacement",
        str(2.0 / (2 * np.pi * f) ** 2),
        "--freq",
        str(f),
        "--t1",
        "0.3",
        "--n-save",
        "31",
        "--body",
        str(body_file),
    ]
    assert main([*common, "--out", str(nc), "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "spin at t1" in out and "lift-off: no" in out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["my-body.json", "run.nc", "run.png"]
    with xr.open_dataset(nc, engine="h5netcdf") as ds:
        assert ds.attrs["accel_amplitude_m_s2"] == pytest.approx(2.0)
        assert ds.attrs["body"] == "my-body.json"  # labelled by the body actually used
        assert ds.sizes["t"] == 31 and ds["spin"].attrs["units"] == "rad/s"
        t = ds["t"].values
    assert png.stat().st_size > 1000
    assert main([*common, "--out", str(csv)]) == 0
    np.testing.assert_allclose(np.loadtxt(csv, delimiter=",", skiprows=1)[:, 0], t)
    capsys.readouterr()
    # --json: the result as JSON on stdout, the human text on stderr
    assert main([*common, "--out", str(nc), "--json"]) == 0
    got = capsys.readouterr()
    res = json.loads(got.out)
    assert res["out"] == str(nc) and res["lift_off"] is False and res["steps"] > 0
    assert "spin at t1" in got.err and f"{res['spin_t1']:.4f}" in got.err
    assert not (tmp_path / "run.png").with_name("run.csv.png").exists()


def test_simulate_defaults_to_the_papers_platform(monkeypatch):
    seen = {}

    def fake(model, y0, t1, **kw):
        seen["base"] = model.base
        raise KeyboardInterrupt  # stop before integrating

    monkeypatch.setattr(rj, "simulate", fake)
    assert main(["simulate"]) == 130
    assert float(seen["base"].accel_amplitude) == 3.0 and float(seen["base"].freq_hz) == 19.0


@pytest.mark.parametrize(
    "argv, match",
    [
        (["simulate", "--accel", "12"], "below g"),
        (["simulate", "--tilt", "0.1"], "--tilt"),
        (["simulate", "--preset", "nope"], "valid presets"),
        (["simulate", "--semi-axes", "0.04,-0.01,0.009"], "semi_axes"),
        (["simulate", "--out", "run.txt"], "--out must end in .nc or .csv"),
        (["simulate", "--drag", "paper-ish"], "--drag"),
        (["simulate", "--n-save", "x"], "--n-save"),
    ],
)
def test_simulate_bad_input(argv, match, capsys):
    assert main(argv) == 2
    _one_line_error(capsys, match)


def test_demo_smoke(tmp_path, capsys):
    rc = main(["demo", "--out", str(tmp_path), "--n-freq", "3", "--fmin", "10", "--fmax", "19", "--t1", "1"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "spin reversal" in out and "resonance scan (3 frequencies" in out
    for name in ("reversal.png", "resonance.png", "resonance.csv", "reversal.csv", "reversal.nc"):
        assert (tmp_path / name).stat().st_size > 0
    spin = np.loadtxt(tmp_path / "resonance.csv", delimiter=",", skiprows=1)[:, 1]
    assert spin[-1] > spin[0]  # 19 Hz spins up faster than 10 Hz, already within 1 s


# ---------------------------------------------------------------- sweep and plot


def test_sweep_default_name_label_resume_refusal_and_plot(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rj.save_body(rj.PRESETS["paper-I"], "mine.json")
    argv = [*TINY_SWEEP, "--body", "mine.json"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    files = list((tmp_path / "out").glob("sweep-*.nc"))
    assert len(files) == 1 and str(files[0].relative_to(tmp_path)) in out
    assert os.fspath(files[0].relative_to(tmp_path)) == _common.default_out(
        "sweep", build_parser().parse_args(argv), ".nc"
    )
    with xr.open_dataset(files[0]) as ds:
        assert ds.attrs["body_label"] == "mine.json"
        assert ds.sizes["freq"] == 2 and not ds["failed"].any()
    # the same file asked to hold another sweep: the refusal names the flag
    assert main([*TINY_SWEEP, "--accel", "2", "--out", str(files[0])]) == 2
    err = _one_line_error(capsys, "--no-resume")
    assert "resume=False" not in err
    # plot: a title from the body used, the predicted resonance drawn
    png = tmp_path / "p.png"
    assert main(["plot", str(files[0]), "--out", str(png)]) == 0
    assert "2 successful" in capsys.readouterr().out and png.stat().st_size > 1000
    # a damaged output is named, with what to do
    for damage in (files[0].read_bytes()[:1500], b"garbage"):
        files[0].write_bytes(damage)
        assert main(argv) == 2
        line = _one_line_error(capsys, str(files[0].relative_to(tmp_path)))
        assert "remove it" in line or "delete" in line


class _no_runtime_warning:
    """No numpy 'All-NaN slice' (or other RuntimeWarning) escapes."""

    def __enter__(self):
        import warnings

        self._cm = warnings.catch_warnings()
        self._cm.__enter__()
        warnings.simplefilter("error", RuntimeWarning)

    def __exit__(self, *exc):
        return self._cm.__exit__(*exc)


def test_all_failed_sweep_is_reported_and_plotted(tmp_path, capsys):
    nc = tmp_path / "si.nc"
    argv = [*TINY_SWEEP, "--fmin", "1", "--fmax", "5", "--drag", "si", "--out", str(nc)]
    with _no_runtime_warning():
        assert main(argv) == 0
        out = capsys.readouterr().out
        assert "all 2 lanes failed" in out and "2 failed (" in out
        assert main(["plot", str(nc)]) == 0
    assert "2 failed" in capsys.readouterr().out
    assert (tmp_path / "si.png").stat().st_size > 1000
    # --json: strict JSON (a failed lane is null, never NaN), the text on stderr
    with _no_runtime_warning():
        assert main([*argv, "--json"]) == 0
    got = capsys.readouterr()

    def strict(text):
        return json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c} in {text}"))

    res = strict(got.out)
    assert res["lanes"] == 2 and res["failed"] == 2 and res["spin"] == [None, None] and "peak" not in res
    assert res["out"] == str(nc) and "all 2 lanes failed" in got.err
    assert main(["plot", str(nc), "--json"]) == 0
    assert strict(capsys.readouterr().out)["out"] == str(tmp_path / "si.png")


def _write_simulate_nc(path):
    xr.Dataset({"spin": ("t", np.zeros(3))}, coords={"t": np.arange(3.0)}).to_netcdf(path, engine="h5netcdf")


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda p: p.with_suffix(".nc").write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 40), "cannot read"),
        (lambda p: p.with_suffix(".nc").write_text("hello"), "cannot read"),
        (lambda p: _write_simulate_nc(p.with_suffix(".nc")), "not a sweep file"),
        (lambda p: p.with_suffix(".csv").write_text("a,b\n1,2\n"), "not a sweep file"),
        (lambda p: p.with_suffix(".csv").write_bytes(b"\xff\xfe\x00\x81" * 20), "not a CSV table"),
        (lambda p: None, "no such sweep file"),
    ],
)
def test_plot_of_a_file_that_is_not_a_sweep(tmp_path, capsys, make, match):
    base = tmp_path / "f"
    make(base)
    path = next(iter(tmp_path.iterdir()), base.with_suffix(".nc"))
    assert main(["plot", str(path)]) == 2
    _one_line_error(capsys, match)


def test_truncated_sweep_file_is_named_with_a_remedy(tmp_path, capsys):
    nc = tmp_path / "s.nc"
    ds = xr.Dataset({"spin": ("freq", np.ones(400))}, coords={"freq": np.linspace(1, 2, 400)})
    ds.to_netcdf(nc, engine="h5netcdf")
    nc.write_bytes(nc.read_bytes()[:2000])
    assert main(["plot", str(nc)]) == 2
    line = _one_line_error(capsys, "s.nc")
    assert "delete it" in line


# ---------------------------------------------------------------- errors, debug, interrupt


@pytest.fixture
def bad_files(tmp_path):
    (tmp_path / "list.json").write_text("[1, 2, 3]")
    (tmp_path / "keys.json").write_text('{"mass": 0.001}')
    (tmp_path / "binary.json").write_bytes(b"\x00\xff\xfe\x81")
    (tmp_path / "text.json").write_text("mass = 1")
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "binary.csv").write_bytes(b"\x00\xff\xfe\x81" * 10)
    return tmp_path


@pytest.mark.parametrize(
    "argv, match",
    [
        (["modes", "--body", "{d}/missing.json"], "does not exist"),
        (["modes", "--body", "{d}/list.json"], "JSON list"),
        (["modes", "--body", "{d}/keys.json"], "lacks the keys"),
        (["modes", "--body", "{d}/binary.json"], "not a JSON text file"),
        (["modes", "--body", "{d}/text.json"], "not valid JSON"),
        (["modes", "--body", "{d}"], "is a folder"),
        (["simulate", "--t1", "0.1", "--out", "{d}/a_file/run.nc"], "is a file, not a folder"),
        (["sweep", "--n-freq", "2", "--out", "{d}/a_file/s.nc"], "is a file, not a folder"),
        (["sensor", "--n-bodies", "2", "--vibration", "{d}/binary.csv"], "binary.csv"),
        (["sensor", "--vibration", "{d}/binary.csv", "--waveform", "square"], "--vibration replaces --waveform"),
        (["sensor", "--n-bodies", "2", "--bank", "{d}/keys.json"], "must hold a non-empty list"),
        (["sensor", "--bank", "{d}/missing.json"], "does not exist"),
        (["design", "--target-hz", "20", "--body", "{d}/list.json"], "JSON list"),
        (["identify", "--paper", "III"], "--paper must be I or II"),
    ],
)
def test_user_mistakes_end_in_one_line(bad_files, capsys, argv, match):
    argv = [a.format(d=bad_files) for a in argv]
    assert main(argv) == 2
    line = _one_line_error(capsys, match)
    assert "Traceback" not in line


def test_debug_shows_the_traceback(tmp_path, capsys):
    assert main(["--debug", "modes", "--body", str(tmp_path / "missing.json")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and err.rstrip().splitlines()[-1].startswith("rattlejax: error: ")
    assert main(["modes", "--body", str(tmp_path / "missing.json"), "--debug"]) == 2  # after the subcommand too
    assert "Traceback" in capsys.readouterr().err


def test_interrupt_names_the_kept_chunks(tmp_path, monkeypatch, capsys):
    out = tmp_path / "s.nc"

    def interrupted(*a, output=None, **kw):
        os.makedirs(os.fspath(output) + ".parts")
        raise KeyboardInterrupt

    monkeypatch.setattr(rj, "sweep", interrupted)
    assert main([*TINY_SWEEP, "--out", str(out)]) == 130
    err = capsys.readouterr().err.strip()
    assert err == f"rattlejax: interrupted; finished chunks are kept in {out}.parts, rerun the same command to resume"
    monkeypatch.setattr(rj, "check_body", lambda *a, **k: (_ for _ in ()).throw(KeyboardInterrupt))
    assert main(["modes"]) == 130
    assert capsys.readouterr().err.strip() == "rattlejax: interrupted"


@pytest.mark.slow
def test_ctrl_c_of_a_running_sweep(tmp_path):
    """A real SIGINT while `rattlejax sweep` runs: one line, exit 130, the chunk folder kept."""
    out = tmp_path / "s.nc"
    env = dict(os.environ, PYTHONUNBUFFERED="1", RATTLEJAX_CACHE_DIR=str(tmp_path / "cache"))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "rattlejax",
            "sweep",
            "--t1",
            "5",
            "--n-freq",
            "64",
            "--chunk-size",
            "8",
            "--quiet",
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        # a shell's background job inherits SIGINT ignored; the user at a terminal does not
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.time() + 600  # start-up and the first compile on a busy machine
    while not (tmp_path / "s.nc.parts").exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.1)
    assert (tmp_path / "s.nc.parts").exists(), "the sweep never started its chunk store"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == (
        f"rattlejax: interrupted; finished chunks are kept in {out}.parts, rerun the same command to resume"
    )
    assert "Traceback" not in err


# ---------------------------------------------------------------- modes, --json


def test_modes_json_and_unstable_rest(capsys):
    assert main(["modes", "--json"]) == 0
    d = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"{c} in JSON"))
    assert d["unstable"] is False and d["predicted_resonance_hz"] == pytest.approx(
        float(rj.predicted_resonance_hz(rj.PRESETS["paper-I"]))
    )
    assert main(["modes", "--com-offset", "-0.009"]) == 0
    out = capsys.readouterr().out
    assert "UNSTABLE" in out and "+13.96" in out and "nan Hz" not in out
    assert main(["modes", "--com-offset", "-0.009", "--json"]) == 0
    d = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"{c} in JSON"))
    assert d["unstable"] is True and d["divergence_rate_per_s"] == pytest.approx(13.96, abs=0.01)
    assert d["uncoupled"]["freq_hz"] is None


def test_modes_equals_the_library_and_loads_its_program_when_repeated(tmp_path, monkeypatch, capsys):
    """`rattlejax modes` splits the analysis into a cached Jacobian program and the
    eigenproblem: its numbers are those of `rj.modes` and `rj.mode_frequencies`, and a
    repeated run loads the program instead of compiling it."""
    from rattlejax._batch import cache as _cache
    from rattlejax.cli import _modes

    monkeypatch.setenv("RATTLEJAX_CACHE_DIR", str(tmp_path / "cache"))
    body = rj.PRESETS["paper-I"]

    def run():
        monkeypatch.setattr(_modes._program, "_compiled", {})  # as in a new process: only the disk remembers
        assert main(["modes", "--spin", "0.5", "--json"]) == 0
        return json.loads(capsys.readouterr().out)

    first = run()
    assert [p.name.split("-")[0] for p in (tmp_path / "cache" / "programs").iterdir()] == ["modes"]
    assert _cache.folder() == str(tmp_path / "cache" / "programs")  # the environment's, as for the library
    m = rj.modes(body, 0.5)
    np.testing.assert_allclose(
        [complex(*z) for z in first["eigenvalues"]], np.asarray(m.eigenvalues), rtol=1e-12, atol=1e-9
    )
    assert first["coupled"]["spin_sensitivity"] == pytest.approx(float(m.sensitivity_coupled), rel=1e-12)
    fc, fu = rj.mode_frequencies(body)
    assert first["rest_closed_form_hz"] == pytest.approx({"coupled": float(fc), "uncoupled": float(fu)}, rel=1e-12)

    def no_compiling(self, leaves, treedef):
        raise AssertionError("compiled again instead of loading the cached program")

    monkeypatch.setattr(_cache.DiskCached, "_compile", no_compiling)
    assert run() == first


def test_compile_cache_dir_is_on_by_default_and_overridable(monkeypatch, tmp_path):
    from rattlejax.cli import cache_dir

    monkeypatch.setenv("RATTLEJAX_CACHE_DIR", str(tmp_path / "c"))
    assert cache_dir() == str(tmp_path / "c")
    for off in ("off", "0", "none", "OFF", "false"):
        monkeypatch.setenv("RATTLEJAX_CACHE_DIR", off)
        assert cache_dir() is None
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    for default in ("", "default"):
        monkeypatch.setenv("RATTLEJAX_CACHE_DIR", default)
        assert cache_dir() == str(tmp_path / "x" / "rattlejax")
    monkeypatch.delenv("RATTLEJAX_CACHE_DIR")
    assert cache_dir() == str(tmp_path / "x" / "rattlejax")  # on by default


@pytest.mark.slow
def test_a_repeated_sweep_loads_its_compiled_program(tmp_path, monkeypatch, capsys):
    """The second identical sweep loads the chunk program written by the first (compiling
    is made to fail), and its numbers are bit-identical; `off` writes nothing."""
    from rattlejax._batch import cache as _cache

    def run(name):
        _cache.chunk_program.cache_clear()  # as in a new process: only the disk remembers
        assert main([*TINY_SWEEP, "--fmax", "30", "--n-freq", "3", "--out", str(tmp_path / name)]) == 0
        return xr.load_dataset(tmp_path / name)

    monkeypatch.setenv("RATTLEJAX_CACHE_DIR", "off")
    plain = run("plain.nc")
    cache = tmp_path / "cache"
    monkeypatch.setenv("RATTLEJAX_CACHE_DIR", str(cache))
    first = run("first.nc")
    written = sorted(p.name for p in (cache / "programs").iterdir())
    # the chunk program and the small one of the body's rest modes
    assert [n.split("-")[0] for n in written] == ["_lane", "body_modes"], written
    assert all(n.endswith(".jaxexe") for n in written), written

    def no_compiling(self, leaves, treedef):
        raise AssertionError("compiled again instead of loading the cached program")

    compile_ = _cache.DiskCached._compile
    monkeypatch.setattr(_cache.DiskCached, "_compile", no_compiling)
    second = run("second.nc")
    monkeypatch.setattr(_cache.DiskCached, "_compile", compile_)
    assert sorted(p.name for p in (cache / "programs").iterdir()) == written
    for ds in (first, second):
        for k in plain.data_vars:
            np.testing.assert_array_equal(ds[k].values, plain[k].values, err_msg=k)
    assert capsys.readouterr().err == ""  # no messages from the cache

    # A damaged entry is a miss: compiled again and rewritten with a warning, not an error.
    (cache / "programs" / written[0]).write_bytes(b"not a program")
    third = run("third.nc")
    np.testing.assert_array_equal(third.spin.values, plain.spin.values)
    assert (cache / "programs" / written[0]).stat().st_size > 1000
    err = capsys.readouterr().err
    assert "warning: rattlejax program cache:" in err and "damaged" in err and "compiling it again" in err


def test_an_interrupt_python_drops_is_sent_again(monkeypatch):
    """Python drops a KeyboardInterrupt raised in a garbage-collector callback; the command
    line's SIGINT handler sends the signal again until the run has seen it."""
    from rattlejax.cli import _Interrupts

    # as at a terminal (a shell's background job inherits SIGINT ignored)
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    it = _Interrupts()
    it.install()
    try:
        assert signal.getsignal(signal.SIGINT) == it._handle
        try:  # the first interrupt, dropped
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)
        except KeyboardInterrupt:
            pass
        with pytest.raises(KeyboardInterrupt):
            time.sleep(10.0)  # the second one comes after about 2 s
        it.seen = True
    finally:
        it.uninstall()
        after = signal.getsignal(signal.SIGINT)
        signal.signal(signal.SIGINT, inherited)
    assert after is signal.default_int_handler


def test_after_import_runs_once_right_after_the_first_import():
    """The one-shot finder behind `lean_xarray`: `then` runs after the module's first import
    (not before, and not for other modules), once, and the finder leaves `sys.meta_path`;
    for a module already imported it runs at once."""
    script = """
import sys
from rattlejax.cli import _after_import
calls = []
hook = _after_import("colorsys", lambda: calls.append("colorsys" in sys.modules and hasattr(sys.modules["colorsys"], "rgb_to_hsv")))
print(calls, hook in sys.meta_path)
import json, colorsys
import colorsys
print(calls, hook in sys.meta_path)
_after_import("json", lambda: calls.append("json"))
print(calls)
"""
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split("\n")[:3] == ["[] True", "[True] False", "[True, 'json']"], r.stdout


def test_lean_xarray_keeps_dask_out_and_dask_arrays_working(tmp_path):
    """In a fresh process, after `lean_xarray`: building and writing a dataset imports neither
    dask nor distributed, and once dask is imported xarray still knows its arrays."""
    pytest.importorskip("dask.array")
    script = f"""
import sys
from rattlejax.cli import lean_xarray
lean_xarray()
import numpy as np, xarray as xr
ds = xr.Dataset({{"a": ("x", np.arange(4.0), {{"units": "m"}})}}, coords={{"x": np.arange(4)}})
ds.to_netcdf({str(tmp_path / "a.nc")!r}, engine="h5netcdf")
print([m in sys.modules for m in ("dask", "dask.array", "distributed")])
import dask.array as da
v = xr.DataArray(da.ones(4, chunks=2), dims="x")
print(v.chunks, type(v.data).__name__, float((v * 2).sum().compute()))
xr.Dataset({{"v": v}}).to_netcdf({str(tmp_path / "b.nc")!r}, engine="h5netcdf")
print(float(xr.load_dataset({str(tmp_path / "b.nc")!r}).v.sum()))
"""
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    lines = r.stdout.strip().splitlines()
    assert lines == ["[False, False, False]", "((2, 2),) Array 8.0", "4.0"], lines


@pytest.mark.parametrize(
    "argv",
    [
        ["modes", "--com-offset", "-2e-3", "--json"],
        ["modes", "--spin", "-5e-1", "--json"],
        ["modes", "--spin", "-.5", "--json"],
        ["modes", "--spin", "-5E-1", "--json"],
    ],
)
def test_negative_numbers_in_any_notation_are_values(argv, capsys):
    """argparse alone reads `-2e-3` as an unknown option ("expected one argument")."""
    assert main(argv) == 0, capsys.readouterr().err
    json.loads(capsys.readouterr().out)


def test_sweep_prints_how_many_lanes_met_tol(tmp_path, capsys):
    assert main([*TINY_SWEEP, "--fmax", "30", "--n-freq", "3", "--out", str(tmp_path / "s.nc")]) == 0
    out = capsys.readouterr().out
    assert "accuracy: 3 of 3 lanes met tol = 1e-06 rad/s, 0 refined, 0 sensitive" in out, out


def test_every_help_text_names_its_default():
    """Each option with a default shows it in its help through argparse's `%(default)s`, so a
    changed default cannot leave a stale help text behind."""
    import argparse

    from rattlejax.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name, sp in sub.choices.items():
        for a in sp._actions:
            d = a.default
            if d is None or d is False or d == argparse.SUPPRESS or isinstance(a, argparse._HelpAction) or not a.help:
                continue
            if "%(default)s" not in a.help:
                missing.append(f"{name} {'/'.join(a.option_strings)} (default {d!r}): {a.help!r}")
    assert not missing, "\n".join(missing)
    # and the rendered help shows the value
    text = " ".join(sub.choices["harvest"].format_help().split())
    assert "(default 1e-9,1e-4)" in text and "(default 60.0)" in text


def test_warnings_and_notes_go_to_stderr():
    """Every `print` of the command line whose text is a warning or a note writes to stderr,
    so that the results on stdout stay clean (read from the sources: some of these need a
    long run to trigger)."""
    import ast
    import pathlib

    import rattlejax.cli

    offenders = []
    for path in sorted(pathlib.Path(rattlejax.cli.__file__).parent.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if not (isinstance(node, ast.Call) and getattr(node.func, "id", None) == "print" and node.args):
                continue
            first = node.args[0]
            parts = first.values if isinstance(first, ast.JoinedStr) else [first]
            head = next((p.value for p in parts if isinstance(p, ast.Constant) and isinstance(p.value, str)), "")
            if re.match(r"(rattlejax: )?(warning|note)\b", head):
                to = {k.arg: ast.unparse(k.value) for k in node.keywords}
                if to.get("file") != "sys.stderr":
                    offenders.append(f"{path.name}:{node.lineno}")
    assert not offenders, offenders


def test_an_unresolved_width_is_explained():
    """The design's verification line says why a width is missing instead of printing nan."""
    from rattlejax.cli._design import _width_text

    assert _width_text(1.25, 0.8) == "width at 0.8 x peak 1.25 Hz"
    text = _width_text(float("nan"), 0.8)
    assert "nan" not in text and "not resolved" in text and "--width-level" in text


def test_long_commands_show_their_phase_on_stderr_unless_quiet(capsys):
    import argparse

    from rattlejax.cli import _common as c
    from rattlejax.cli import build_parser

    with c.phase(argparse.Namespace(quiet=False), "harvest: something long"):
        print("result")
    out = capsys.readouterr()
    assert out.out == "result\n"
    lines = out.err.splitlines()
    assert lines[0] == "rattlejax: harvest: something long ..."
    assert re.fullmatch(r"rattlejax: harvest: something long: done in \d+\.\d s", lines[1])
    with c.phase(argparse.Namespace(quiet=True), "quiet"):
        pass
    assert capsys.readouterr().err == ""
    # every command that can take more than a few seconds takes --quiet
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name in ("sweep", "harvest", "design", "identify", "sensor", "demo"):
        assert any("--quiet" in a.option_strings for a in sub.choices[name]._actions), name


def test_every_command_takes_json():
    """The shared grammar the top-level help promises: --json on every command."""
    import argparse

    from rattlejax.cli import build_parser

    parser = build_parser()
    assert "--json prints the result as JSON" in parser.description
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    lacking = [n for n, sp in sub.choices.items() if not any("--json" in a.option_strings for a in sp._actions)]
    assert not lacking, lacking


def _check_cf_file(path):
    """One convention for every NetCDF file the command line writes."""
    import h5py

    with xr.open_dataset(path, engine="h5netcdf") as ds:
        assert ds.attrs["Conventions"] == "CF-1.8", path
        for key in ("title", "history", "references", "rattlejax_version"):
            assert ds.attrs.get(key), (path, key)
        assert "rattlejax" in ds.attrs["history"] and "Nanda" in ds.attrs["references"]
        missing = [k for k, v in ds.variables.items() if "long_name" not in v.attrs or "units" not in v.attrs]
        missing = [k for k in missing if "flag_values" not in ds[k].attrs and ds[k].dtype != bool]
        assert not missing, (path, missing)
        coords = list(ds.coords)
    with h5py.File(path, "r") as f:
        filled = [k for k in coords if k in f and "_FillValue" in f[k].attrs]
        assert not filled, (path, filled)
        as_bytes = [k for k in f if isinstance(f[k], h5py.Dataset) and f[k].dtype.kind == "S"]
        assert not as_bytes, (path, as_bytes)  # booleans are 0/1 integers with CF flags


def _check_csv_file(path, nc_path):
    """The CSV twin of a NetCDF file: one header row, each column `name [unit]` with the
    NetCDF variable's unit, or `name` alone where the variable has none (flags, booleans)."""
    header = path.read_text().splitlines()[0].split(",")
    with xr.open_dataset(nc_path, engine="h5netcdf") as ds:
        units = {k: v.attrs.get("units") or None for k, v in ds.variables.items()}
        dims = set(ds.dims)
    wrong = []
    for head in header:
        m = re.fullmatch(r"(\w+)(?: \[([^\]]+)\])?", head)
        if m is None or (m[1] not in units and m[1] not in dims) or m[2] != units.get(m[1]):
            wrong.append((head, units.get(m[1]) if m else None))
    assert not wrong, (path, wrong)
    assert any("[" in h for h in header), header


def test_every_netcdf_file_describes_itself(tmp_path):
    """Sweep, simulate and harvest (a map and a recorded vibration) files: CF-1.8 with a title,
    a history and the paper, units and long names on every variable, CF flags on booleans (no
    booleans as bytes), no fill value on coordinates; and their CSV twins, `name [unit]` in
    the header."""
    files = {
        "sweep": (tmp_path / "s.nc", [*TINY_SWEEP]),
        "simulate": (tmp_path / "r.nc", ["simulate", "--t1", "0.2", "--n-save", "11"]),
        "harvest": (
            tmp_path / "h.nc",
            ["harvest", "--freq", "19", "--accel", "3", "--load", "1e-7", "--t1", "0.5", "--t-avg", "0.25", "--quiet"],
        ),
        "vibration": (
            tmp_path / "v.nc",
            [
                "harvest",
                "--vibration",
                "docs/data/example_accel.csv",
                "--periodic",
                "--load",
                "1e-7",
                "--t1",
                "0.5",
                "--t-avg",
                "0.25",
                "--quiet",
            ],
        ),
    }
    for name, (path, argv) in files.items():
        assert main([*argv, "--out", str(path)]) == 0, name
        _check_cf_file(path)
        # the same run as CSV: units in the header, as in the NetCDF file
        assert main([*argv, "--out", str(path.with_suffix(".csv"))]) == 0, name
        _check_csv_file(path.with_suffix(".csv"), path)
    # `rattlejax plot` reads the sweep CSV back, units included
    from rattlejax.cli._plot import load

    ds = load(str(tmp_path / "s.csv"))
    assert ds["spin"].attrs["units"] == "rad/s" and ds["freq"].attrs["units"] == "Hz"
    assert ds.sizes["freq"] == 2 and ds["failed"].dtype == bool
