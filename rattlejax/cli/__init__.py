"""The `rattlejax` command line, at the edge of the package: it calls only the public API.

`main(argv)` parses the arguments and runs one subcommand; each subcommand lives in its
own module (`_simulate`, `_sweep`, ...) exposing `register(subparsers)`, which adds a
parser whose `func(args) -> int` runs it. Building the parser imports no jax, so
`--help` and argument errors are immediate. Every user mistake ends in one line
`rattlejax: error: ...` on stderr and exit status 2 (`--debug` shows the traceback).
"""

from __future__ import annotations

import argparse
import atexit
import json
import os
import sys
import traceback
import warnings

import rattlejax as rj

from . import (
    _animate,
    _demo,
    _design,
    _harvest,
    _identify,
    _modes,
    _plot,
    _sensor,
    _simulate,
    _sweep,
)
from ._common import DEFAULT_ACCEL, DEFAULT_FREQ, DRAG_CHOICES, Parser

__all__ = ["build_parser", "cache_dir", "console_main", "main"]

# In the order `--help` lists them.
_COMMANDS = (_simulate, _demo, _modes, _identify, _sweep, _plot, _design, _harvest, _sensor, _animate)


def build_parser() -> argparse.ArgumentParser:
    """The parser of `rattlejax` and all its subcommands (imports no jax)."""
    parser = Parser(
        prog="rattlejax",
        description="Differentiable rattleback simulator (Nanda, Singla & Karami 2016). SI units, Hz for "
        "frequencies. Every subcommand shares one grammar: --out PATH is the file it writes (its "
        "extension picks the format; default out/<command>-<hash of the arguments>.<ext>), --json prints "
        f"the result as JSON, --accel is in m/s^2 (default {DEFAULT_ACCEL:g}), --freq in Hz (default "
        f"{DEFAULT_FREQ:g}), --drag is one of {','.join(DRAG_CHOICES)} (default none), --quiet silences "
        "the progress that long commands show on stderr. Old option spellings still work, with a "
        "one-line deprecation note on stderr.",
    )
    parser.add_argument("--version", action="version", version=f"rattlejax {rj.__version__}")
    parser.add_argument("--debug", action="store_true", help="show the full traceback of an error")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for mod in _COMMANDS:
        mod.register(sub)
    for p in sub.choices.values():
        p.add_argument(
            "--debug", action="store_true", default=argparse.SUPPRESS, help="show the full traceback of an error"
        )
    return parser


# Mistakes a user can make: bad values, bad or missing files. Anything else is a bug and
# keeps its traceback.
_USER_ERRORS = (ValueError, TypeError, OSError, RuntimeError)  # RuntimeError: a solve that failed


def _describe(e: BaseException) -> str:
    """One line for a user's mistake, naming the file and what to do where there is one."""
    if isinstance(e, json.JSONDecodeError):
        return f"not valid JSON: {e.msg} at line {e.lineno}, column {e.colno}"
    if isinstance(e, UnicodeDecodeError):
        return "a file given as text (JSON or CSV) is binary or not UTF-8 text"
    if isinstance(e, OSError) and e.filename is not None:
        name = os.fspath(e.filename)
        if isinstance(e, FileNotFoundError):
            return f"{name!r} does not exist"
        if isinstance(e, IsADirectoryError):
            return f"{name!r} is a folder; give a file"
        if isinstance(e, NotADirectoryError):
            return f"{name!r}: a part of this path is a file, not a folder"
        if isinstance(e, FileExistsError):
            return f"{name!r} exists and is not a folder; choose another --out"
        if isinstance(e, PermissionError):
            return f"{name!r}: permission denied"
        return f"{name!r}: {e.strerror or e}"
    if isinstance(e, OSError) and not isinstance(e, ValueError):
        return (
            f"a file could not be read or written ({e}); if it is a damaged output of an earlier run, "
            "delete it and rerun"
        )
    text = str(e) or type(e).__name__
    marker = "did not find a match in any of xarray's currently installed IO backends"
    if marker in text:  # xarray's long message: keep what precedes it, name the problem
        return text[: text.index(marker)] + "a file is neither NetCDF nor CSV (xarray found no reader for it)"
    return text


def _one_line(text: str) -> str:
    return " ".join(s.strip() for s in text.splitlines() if s.strip())


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"rattlejax: warning: {_one_line(str(message))}", file=sys.stderr)


def cache_dir() -> str | None:
    """Where compiled programs are kept between runs (None: no cache), for the library and
    the command line alike: `rattlejax._batch.cache.cache_dir`. The command line also keeps JAX's
    persistent compilation cache there (`xla/`), for every other jitted function."""
    from .._batch.cache import cache_dir as where

    return where()


def _use_compile_cache() -> str | None:
    """Turn on JAX's persistent compilation cache for this process (before jax is imported)
    and return the cache folder (None: off). An explicit `JAX_COMPILATION_CACHE_DIR` wins."""
    d = cache_dir()
    if d is None:
        return None
    if "JAX_COMPILATION_CACHE_DIR" not in os.environ and "jax" not in sys.modules:
        os.environ["JAX_COMPILATION_CACHE_DIR"] = os.path.join(d, "xla")
        os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")  # small programs too
        # XLA:CPU logs a harmless feature-name mismatch (+prefer-no-gather) for every program
        # it loads from the cache on some CPUs; errors that matter still raise.
        os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")
    return d


def lean_xarray() -> None:
    """Spare this process the import of `dask.array` and `distributed` (about 1.5 s) that
    xarray performs, when dask is installed, to check each new variable against dask's
    array type and to choose a lock for each file it writes. Exact as long as dask is not
    imported: a dask array, collection or scheduler cannot exist before then, and from then
    on the checks are xarray's own. Called by the subcommands that build datasets; without the
    xarray internals it expects, it does nothing."""
    import importlib
    import importlib.util

    try:
        from xarray.backends import locks, writers
        from xarray.namedarray import pycompat, utils
    except ImportError:
        return
    table = getattr(pycompat, "_cached_duck_array_modules", None)
    base = getattr(pycompat, "DuckArrayModule", None)
    if not isinstance(table, dict) or base is None or "dask" in table or "dask" in sys.modules:
        return
    if importlib.util.find_spec("dask") is None:
        return

    class _DaskArrayType(type):
        def __instancecheck__(cls, obj):
            m = sys.modules.get("dask.array")
            return m is not None and isinstance(obj, m.Array)

        def __subclasscheck__(cls, sub):
            m = sys.modules.get("dask.array")
            return m is not None and issubclass(sub, m.Array)

    class _LazyDask(base):
        """xarray's record of dask, which imports dask only when it is read."""

        def __init__(self):
            self.type = (_DaskArrayType("DaskArray", (), {}),)
            self.available = True

        @property
        def module(self):
            return importlib.import_module("dask")

        @property
        def version(self):
            return base("dask").version

    get_scheduler = getattr(locks, "get_dask_scheduler", None)
    is_collection = getattr(utils, "is_dask_collection", None)
    if (
        get_scheduler is None
        or is_collection is None
        or getattr(writers, "get_dask_scheduler", None) is not get_scheduler
    ):
        return
    table["dask"] = _LazyDask()

    def is_dask_collection(x):
        return "dask" in sys.modules and is_collection(x)  # nothing is one before dask is imported

    utils.is_dask_collection = is_dask_collection

    def get_dask_scheduler(get=None, collection=None):
        if "dask" not in sys.modules:
            return None  # no dask scheduler can be running
        return get_scheduler(get, collection)

    for module in (locks, writers):
        setattr(module, "get_dask_scheduler", get_dask_scheduler)  # noqa: B010 - not exported names


class _after_import:
    """Run `then()` once module `name` has been imported: at once if it is already, else
    right after its first import (a one-shot finder on `sys.meta_path`), so that a command
    that fails on its arguments never imports it."""

    def __init__(self, name: str, then):
        self.name, self.then = name, then
        if name in sys.modules:
            then()
        else:
            sys.meta_path.insert(0, self)

    def find_spec(self, fullname, path=None, target=None):
        if fullname != self.name:
            return None
        import importlib.util

        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(fullname)
        loader = spec.loader if spec is not None else None
        if loader is None or not hasattr(loader, "exec_module"):
            return spec
        run, then = loader.exec_module, self.then

        def exec_module(module):
            run(module)
            then()

        loader.exec_module = exec_module  # this module's own loader object
        return spec


class _Interrupts:
    """SIGINT raises KeyboardInterrupt, and is sent again every 2 s until `main` has seen it:
    Python drops an interrupt that lands in a garbage-collector callback (jax has one),
    which would otherwise leave a Ctrl-C unanswered while the run goes on."""

    def __init__(self):
        self.seen = False
        self.old = None

    def install(self) -> None:
        import signal
        import threading

        if threading.current_thread() is not threading.main_thread():
            return
        if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
            return  # someone else's handler (or SIGINT ignored): leave it
        self.old = signal.signal(signal.SIGINT, self._handle)

    def uninstall(self) -> None:
        import signal

        if self.old is not None:
            signal.signal(signal.SIGINT, self.old)
            self.old = None

    def _handle(self, signum, frame):
        import threading

        t = threading.Timer(2.0, self._again, args=(signum,))
        t.daemon = True
        t.start()
        raise KeyboardInterrupt

    def _again(self, signum) -> None:
        if not self.seen and self.old is not None:
            os.kill(os.getpid(), signum)


def main(argv: list[str] | None = None) -> int:
    """Run the command line `rattlejax ARGV...`; returns the exit status.

    0 on success, 2 for a user's mistake (one line on stderr), 130 when interrupted.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version, or an argument error already printed
        return int(e.code or 0) if not isinstance(e.code, str) else 2
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    _use_compile_cache()
    from .._batch import pool

    start_work = pool.set_start_work(pool.CLI_START_WORK)  # one batch: workers if large
    hook = _after_import("xarray", lean_xarray) if getattr(args, "datasets", False) else None
    old_show = warnings.showwarning
    warnings.showwarning = _show_warning
    interrupts = _Interrupts()
    interrupts.install()
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        interrupts.seen = True
        kept = getattr(args, "resume_dir", None)
        if kept and os.path.isdir(kept):
            msg = f"interrupted; finished chunks are kept in {kept}, rerun the same command to resume"
        else:
            msg = "interrupted"
        if args.debug:
            traceback.print_exc()
        print(f"rattlejax: {msg}", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into e.g. `head`
        try:  # nothing more can reach the reader; silence the flush at exit
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return 0
    except _USER_ERRORS as e:
        if args.debug:
            traceback.print_exc()
        print(f"rattlejax: error: {_one_line(_describe(e))}", file=sys.stderr)
        return 2
    finally:
        if hook in sys.meta_path:
            sys.meta_path.remove(hook)
        pool.set_start_work(start_work)
        interrupts.seen = True
        interrupts.uninstall()
        warnings.showwarning = old_show


def console_main() -> None:
    """Entry point of the `rattlejax` executable and `python -m rattlejax`: `main`, then exit.

    Once `main` has returned, its output is flushed, the exit handlers (`atexit`: the worker
    pool, logging, Dask) have run, and no other Python thread is left, the process leaves
    at once (`os._exit`) instead of tearing the interpreter down module by module: with JAX
    and XLA loaded that teardown took 0.4-0.6 s of every command. After Ctrl-C it leaves
    at once even when threads remain (once the finished chunks are on disk): an
    interrupted XLA computation on other threads can otherwise keep the interpreter from
    shutting down.
    """
    code = main()
    if code == 130 or ("jax" in sys.modules and _only_daemon_threads_left()):
        _flush()
        if code != 130:
            atexit._run_exitfuncs()  # what a normal exit runs first  # pyright: ignore[reportAttributeAccessIssue]
            _flush()
        os._exit(code)
    raise SystemExit(code)


def _only_daemon_threads_left() -> bool:
    """No Python thread but this one and daemon threads (which an exit does not wait for),
    and no profiler or debugger waiting for the call to return."""
    import threading

    if sys.getprofile() is not None or sys.gettrace() is not None:
        return False  # a profiler or debugger (`python -m cProfile`) reports after the call
    me = threading.current_thread()
    return all(t is me or t.daemon or not t.is_alive() for t in threading.enumerate())


def _flush() -> None:
    for f in (sys.stdout, sys.stderr):
        try:
            f.flush()
        except (OSError, ValueError):  # a closed pipe: nothing more can reach the reader
            pass
