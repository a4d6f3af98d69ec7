"""A worker process of `rattlejax._batch.pool`: `python -m rattlejax._batch.worker FD_IN FD_OUT`.

Pins itself to `RATTLEJAX_WORKER_CORE` (before jax starts, so that XLA's thread pool has
one thread), turns on the caller's program cache, then runs `(fn, args)` messages from
`FD_IN` and answers `(True, result)` or `(False, exception)` on `FD_OUT` until `FD_IN`
closes. SIGINT is ignored: the calling process handles Ctrl-C and stops the workers.
"""

from __future__ import annotations

import os
import signal
import sys


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    fd_in, fd_out = int(argv[0]), int(argv[1])
    core = os.environ.get("RATTLEJAX_WORKER_CORE")
    if core is not None and hasattr(os, "sched_setaffinity"):
        try:
            os.sched_setaffinity(0, {int(core)})
        except (OSError, ValueError):
            pass
    from . import pool

    cache = os.environ.get("RATTLEJAX_PROGRAM_CACHE")
    if cache:  # the caller's setting, where it overrode the environment's
        from . import cache as program_cache

        program_cache.use(None if cache == "off" else cache)
    import jax  # noqa: F401 - start the backend before the first task (in parallel with the caller)

    jax.devices()
    while True:
        try:
            fn, args = pool.recv(fd_in)
        except EOFError:
            return 0
        try:
            reply = (True, fn(*args))
        except BaseException as e:  # noqa: BLE001 - sent back to the caller, which reports it
            reply = (False, e)
        try:
            try:
                pool.send(fd_out, reply)
            except OSError:
                raise
            except Exception as e:  # noqa: BLE001 - an exception or result that does not pickle
                pool.send(fd_out, (False, RuntimeError(f"{type(reply[1]).__name__}: {reply[1]} ({e})")))
        except OSError:  # the caller has gone (stopped the pool, or was interrupted)
            return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
