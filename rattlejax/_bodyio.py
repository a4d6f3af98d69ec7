"""A body as JSON: a versioned, human-readable file format for a single `Rattleback`.

The file is one JSON object:

```json
{"format": "rattlejax.body", "version": 1,
 "mass": 0.0007, "semi_axes": [0.047, 0.010366, 0.009968],
 "principal_inertia": [2.8e-08, 3.2e-07, 3.2e-07], "delta": 0.1638, "com_offset": 0.0,
 "units": {"mass": "kg", "semi_axes": "m", "principal_inertia": "kg m^2", "delta": "rad",
           "com_offset": "m"}}
```

Files that hold more than a body (the output of `rattlejax design` or `rattlejax
identify --out`) carry it under a top-level `"body"` key; `load_body` reads those too,
as well as the unversioned files of earlier releases (the same keys without `format`
and `version`).
"""

from __future__ import annotations

import json
import math
import os
import pathlib

import numpy as np

from ._body import Rattleback

FORMAT = "rattlejax.body"
VERSION = 1
_UNITS = {"mass": "kg", "semi_axes": "m", "principal_inertia": "kg m^2", "delta": "rad", "com_offset": "m"}
_REQUIRED = ("mass", "semi_axes", "principal_inertia", "delta")


def body_to_dict(body: Rattleback) -> dict:
    """A JSON-ready description of one body, in SI units and rad.

    **Arguments:**

    - `body`: a single `Rattleback` (scalar `mass`; not a batch).

    **Returns:**

    A dict with `"format": "rattlejax.body"`, `"version": 1`, `mass` (kg), `semi_axes` (m),
    `principal_inertia` (kg m^2), `delta` (rad), `com_offset` (m) and their `units`.

    **Raises:**

    `TypeError` if `body` is not a `Rattleback`; `ValueError` for a batch of bodies.
    """
    if not isinstance(body, Rattleback):
        raise TypeError(f"body must be a rattlejax.Rattleback, got {type(body).__name__}")
    if np.ndim(body.mass) != 0:
        raise ValueError(
            f"body_to_dict takes a single body, got a batch of shape {np.shape(body.mass)}; write one file per body"
        )
    return {
        "format": FORMAT,
        "version": VERSION,
        "mass": float(body.mass),
        "semi_axes": [float(x) for x in np.asarray(body.semi_axes)],
        "principal_inertia": [float(x) for x in np.asarray(body.principal_inertia)],
        "delta": float(body.delta),
        "com_offset": float(body.com_offset),
        "units": dict(_UNITS),
    }


def _number(d: dict, key: str, where: str) -> float:
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{where}: {key!r} must be a finite number ({_UNITS[key]}), got {v!r}")
    return float(v)


def _triple(d: dict, key: str, where: str) -> list[float]:
    v = d[key]
    if (
        not isinstance(v, list)
        or len(v) != 3
        or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
    ):
        raise ValueError(f"{where}: {key!r} must be a list of 3 finite numbers ({_UNITS[key]}), got {v!r}")
    return [float(x) for x in v]


def body_from_dict(d: dict, *, source: str = "body") -> Rattleback:
    """The body described by `d`, the inverse of `body_to_dict`.

    Accepts a versioned body (`"format": "rattlejax.body"`), an unversioned one (the same
    keys without `format`/`version`, as written by earlier releases) and a dict that
    holds either under a top-level `"body"` key. `com_offset` defaults to 0.

    **Arguments:**

    - `d`: the decoded JSON object.
    - `source`: what to call `d` in error messages (e.g. the file name).

    **Returns:**

    A `Rattleback`.

    **Raises:**

    `ValueError` naming `source` and the problem: not a JSON object, another format, a
    newer version, missing keys, or values of the wrong type or length.
    """
    if not isinstance(d, dict):
        raise ValueError(f"{source}: expected a JSON object describing one body, got a JSON {_json_type(d)}")
    if "body" in d and not any(k in d for k in _REQUIRED):
        return body_from_dict(d["body"], source=source)
    fmt = d.get("format")
    if fmt is not None and fmt != FORMAT:
        raise ValueError(f"{source}: format {fmt!r} is not a body file (expected {FORMAT!r})")
    version = d.get("version", VERSION if fmt is not None else None)
    if fmt is not None and not (isinstance(version, int) and 1 <= version <= VERSION):
        raise ValueError(
            f"{source}: body file version {version!r} is not supported (this rattlejax reads version "
            f"{VERSION}; a newer file needs a newer rattlejax)"
        )
    missing = [k for k in _REQUIRED if k not in d]
    if missing:
        raise ValueError(
            f"{source}: the body lacks the keys {', '.join(missing)} (has {', '.join(sorted(d)) or 'none'})"
        )
    return Rattleback(
        _number(d, "mass", source),
        _triple(d, "semi_axes", source),
        _triple(d, "principal_inertia", source),
        _number(d, "delta", source),
        _number(d, "com_offset", source) if "com_offset" in d else 0.0,
    )


def _json_type(x) -> str:
    return {list: "list", str: "string", int: "number", float: "number", bool: "boolean", type(None): "null"}.get(
        type(x), type(x).__name__
    )


def save_body(body: Rattleback, path: str | os.PathLike) -> pathlib.Path:
    """Write one body as a versioned JSON file (see `body_to_dict`), creating its folder.

    **Arguments:**

    - `body`: a single `Rattleback`.
    - `path`: the file to write (conventionally ending in `.json`).

    **Returns:**

    The path written, as a `pathlib.Path`.

    **Raises:**

    `ValueError` naming the path when it cannot be written (a missing or read-only folder that
    cannot be created, `/proc`), besides `body_to_dict`'s errors.
    """
    d = body_to_dict(body)
    path = pathlib.Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(d, indent=1) + "\n")
    except OSError as e:
        raise ValueError(f"cannot write the body file {str(path)!r}: {e.strerror or e}") from None
    return path


def load_body(path: str | os.PathLike) -> Rattleback:
    """Read a body written by `save_body`, `rattlejax design` or `rattlejax identify --out`.

    **Arguments:**

    - `path`: a JSON file (see `body_from_dict` for what it may hold).

    **Returns:**

    A `Rattleback`.

    **Raises:**

    `ValueError` naming the file and what is wrong with it: missing, a folder,
    unreadable, not JSON, or not a body.
    """
    name = os.fspath(path)
    try:
        text = pathlib.Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValueError(f"body file {name!r} does not exist") from None
    except IsADirectoryError:
        raise ValueError(f"body file {name!r} is a folder, not a JSON file") from None
    except UnicodeDecodeError:
        raise ValueError(f"body file {name!r} is not a JSON text file (it is not UTF-8 text)") from None
    except OSError as e:
        raise ValueError(f"cannot read body file {name!r}: {e.strerror or e}") from None
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(
            f"body file {name!r} is not valid JSON ({e.msg} at line {e.lineno}, column {e.colno})"
        ) from None
    return body_from_dict(d, source=f"body file {name!r}")
