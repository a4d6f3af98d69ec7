"""Start-up of the command line and of a batch script: a first run from an empty cache against the same again.

Each round runs every command once from its own empty cache folder (`RATTLEJAX_CACHE_DIR`;
the first run: it traces, lowers and compiles, and fills the cache), then the same command
`--repeat` times more (the repeated runs: they load what the first wrote). Sweeps run with
`--no-resume`, so that a repeat computes again instead of reading the finished file. Wall
time and CPU time (user + system, the process and its children) of whole processes.

    python benchmarks/startup.py [--rounds 2] [--repeat 3] [--quick] [--out benchmarks/startup.json]

Prints a Markdown table and writes the numbers as JSON. Nothing here is asserted by the
tests (`tests/test_benchmarks.py` runs `--quick` once to see that it works).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from cluster_scaling import cpu_model  # noqa: E402 - a sibling script

#: The batch script of a Python user: a plain sweep, no command line (it uses the same
#: program cache by default).
SCRIPT = (
    "import numpy as np\n"
    "import rattlejax as rj\n"
    "rj.sweep(rj.PRESETS['paper-I'], np.linspace(0.5, 38, {lanes}), {extra}progress=False)\n"
)

#: (label, arguments after `rattlejax`, or `[PYTHON, source]` for a script run with
#: `python -c`); "{out}" is a fresh output folder.
PYTHON = "<python -c>"
COMMANDS = [
    (
        "a script: `rj.sweep(rj.PRESETS['paper-I'], np.linspace(0.5, 38, 1024), progress=False)`",
        [PYTHON, SCRIPT.format(lanes=1024, extra="")],
    ),
    ("`rattlejax sweep` (default: 1024 lanes)", ["sweep", "--quiet", "--no-resume", "--out", "{out}/s1024.nc"]),
    ("`rattlejax sweep --n-freq 16`", ["sweep", "--n-freq", "16", "--quiet", "--no-resume", "--out", "{out}/s16.nc"]),
    ("`rattlejax modes --preset paper-I`", ["modes", "--preset", "paper-I"]),
    ("`rattlejax --help`", ["--help"]),
    ("an argument error: `rattlejax sweep --n-freq 0`", ["sweep", "--n-freq", "0"]),
]
QUICK = [
    ("a script: `rj.sweep(..., 4 lanes, t1=0.5)`", [PYTHON, SCRIPT.format(lanes=4, extra="t1=0.5, ")]),
    ("`rattlejax --help`", ["--help"]),
]


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rounds", type=int, default=2, help="empty-cache rounds (default 2)")
    p.add_argument("--repeat", type=int, default=3, help="repeated runs after each first run (default 3)")
    p.add_argument("--quick", action="store_true", help="one tiny sweep and --help (a smoke test)")
    p.add_argument("--out", default=os.path.join(HERE, "startup.json"), help="JSON results")
    a = p.parse_args(argv)
    if a.rounds < 1 or a.repeat < 1:
        p.error("--rounds and --repeat must be >= 1")
    return a


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_once(args: list[str], env: dict, out: str) -> dict:
    """One whole `rattlejax ARGS` (or `python -c SOURCE`) process: wall and CPU seconds, exit status."""
    if args[0] == PYTHON:
        cmd = [sys.executable, "-c", args[1]]
    else:
        cmd = [sys.executable, "-m", "rattlejax", *(a.format(out=out) for a in args)]
    cpu0, t0 = _children_cpu(), time.perf_counter()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, _children_cpu() - cpu0
    return {"wall_s": round(wall, 3), "cpu_s": round(cpu, 3), "rc": r.returncode, "stderr": r.stderr[-500:]}


def main(argv=None) -> int:
    a = parse_args(argv)
    commands = QUICK if a.quick else COMMANDS
    rounds = 1 if a.quick else a.rounds
    repeat = 1 if a.quick else a.repeat
    results = {label: {"first": [], "repeated": []} for label, _ in commands}
    work = tempfile.mkdtemp(prefix="rattlejax-startup-")
    try:
        for rnd in range(rounds):
            out = os.path.join(work, f"out{rnd}")
            os.makedirs(out)
            for i, (label, args) in enumerate(commands):
                # each command from its own empty cache (the script and the CLI share one folder)
                env = {**os.environ, "RATTLEJAX_CACHE_DIR": os.path.join(work, f"cache{rnd}-{i}")}
                env.pop("JAX_COMPILATION_CACHE_DIR", None)
                first = run_once(args, env, out)
                results[label]["first"].append(first)
                reps = [run_once(args, env, out) for _ in range(repeat)]
                results[label]["repeated"].extend(reps)
                then = ", ".join(f"{r['wall_s']:.2f}" for r in reps)
                print(f"round {rnd + 1}: {label}: first {first['wall_s']:.2f} s, then {then} s", file=sys.stderr)
    finally:
        shutil.rmtree(work, ignore_errors=True)

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    rows = []
    for label, _ in commands:
        r = results[label]
        first = [x["wall_s"] for x in r["first"]]
        reps = [x["wall_s"] for x in r["repeated"]]
        med_first, med_rep = statistics.median(first), statistics.median(reps)
        rows.append(
            {
                "command": label,
                "first_wall_s": first,
                "repeated_wall_s": reps,
                "first_cpu_s": [x["cpu_s"] for x in r["first"]],
                "repeated_cpu_s": [x["cpu_s"] for x in r["repeated"]],
                "exit_status": sorted({x["rc"] for x in r["first"] + r["repeated"]}),
                "ratio_of_medians": round(med_first / med_rep, 2) if med_rep > 0 else None,
            }
        )
    report = {
        "machine": {
            "cores": os.cpu_count(),
            "cpu_model": cpu_model(),
            "platform": platform.platform(),
            "python": platform.python_version(),
            "load_average_end": load,
        },
        "rounds": rounds,
        "repeat": repeat,
        "rows": rows,
    }
    with open(a.out, "w") as f:
        json.dump(report, f, indent=1)
    m = report["machine"]
    print(f"Machine: {m['cores']} cores, {m['cpu_model']}; load average {load} at the end.\n")
    print(
        "| command | first run (empty cache), s | repeated, s | first / repeated (medians) | CPU first / repeated, s |"
    )
    print("|---|---|---|---|---|")
    for r in rows:
        cpu_f, cpu_r = statistics.median(r["first_cpu_s"]), statistics.median(r["repeated_cpu_s"])
        print(
            f"| {r['command']} | {', '.join(f'{x:.2f}' for x in r['first_wall_s'])} "
            f"| {', '.join(f'{x:.2f}' for x in r['repeated_wall_s'])} | {r['ratio_of_medians']}x "
            f"| {cpu_f:.1f} / {cpu_r:.1f} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
