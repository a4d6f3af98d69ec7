"""Execute the notebooks of this folder in place, so that they are stored with their outputs.

The stored outputs are what a reader sees on a repository browser and on the reference site
(`make docs` renders the notebooks without executing them). The test suite executes the
notebooks again on every run (`tests/test_notebooks.py`), so a notebook that stops working
is caught even if its stored outputs are old. Rerun this after changing a notebook or the
code it shows, from the top of the repository:

    .venv/bin/python notebooks/store_outputs.py                  # every notebook
    .venv/bin/python notebooks/store_outputs.py notebooks/x.ipynb

Only outputs and execution counts change; code and markdown cells are left as they are.
Figures are stored inline (matplotlib's notebook backend), so `MPLBACKEND` is ignored here.
"""

from __future__ import annotations

import os
import pathlib
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parent


def store_outputs(path: pathlib.Path, timeout: float = 1200.0) -> None:
    """Execute the notebook at `path` in a scratch folder (files it writes are dropped) and
    write it back with its outputs."""
    import nbclient
    import nbformat

    nb = nbformat.read(path, as_version=4)
    with tempfile.TemporaryDirectory() as scratch:
        client = nbclient.NotebookClient(
            nb,
            timeout=timeout,
            kernel_name="python3",
            record_timing=False,  # no timestamps in the cells: reruns differ only where outputs do
            resources={"metadata": {"path": scratch}},
        )
        client.execute()
    nbformat.write(nb, path)


def main(argv: list[str]) -> int:
    os.environ.pop("MPLBACKEND", None)  # inline figures, not a file backend
    paths = [pathlib.Path(a).resolve() for a in argv] or sorted(HERE.glob("*.ipynb"))
    for path in paths:
        t0 = time.perf_counter()
        store_outputs(path)
        print(f"{path.name}: executed and stored in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
