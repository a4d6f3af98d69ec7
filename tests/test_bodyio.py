"""Body JSON files (rattlejax/_bodyio.py): versioned round trip, older files, clear errors."""

import json

import numpy as np
import pytest

import rattlejax as rj


def _leaves(b):
    return [np.asarray(x) for x in (b.mass, b.semi_axes, b.principal_inertia, b.delta, b.com_offset)]


def test_round_trip_is_exact_and_versioned(tmp_path):
    body = rj.Rattleback.solid_ellipsoid(7e-4, (0.047, 0.010366, 0.009968), 0.1638, -1.25e-3)
    path = rj.save_body(body, tmp_path / "sub" / "b.json")
    d = json.loads(path.read_text())
    assert d["format"] == "rattlejax.body" and d["version"] == 1
    assert d["units"]["principal_inertia"] == "kg m^2"
    back = rj.load_body(path)
    for a, b in zip(_leaves(body), _leaves(back)):
        np.testing.assert_array_equal(a, b)  # JSON floats round-trip exactly
    assert rj.body_to_dict(rj.body_from_dict(d)) == d


def test_reads_unversioned_and_nested_files(tmp_path):
    p1 = rj.PRESETS["paper-I"]
    old = {k: v for k, v in rj.body_to_dict(p1).items() if k not in ("format", "version")}
    (tmp_path / "old.json").write_text(json.dumps(old))
    del old["com_offset"]  # optional, 0 by default
    (tmp_path / "design.json").write_text(json.dumps({"target_hz": 20.0, "linear": {}, "body": old}))
    for name in ("old.json", "design.json"):
        for a, b in zip(_leaves(p1), _leaves(rj.load_body(tmp_path / name))):
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "content, match",
    [
        ("[1, 2]", "JSON list"),
        ('{"mass": 1e-3}', "lacks the keys semi_axes, principal_inertia, delta"),
        ('{"mass": 1e-3, "semi_axes": [1, 2], "principal_inertia": [1, 1, 1], "delta": 0}', "semi_axes"),
        ('{"mass": "heavy", "semi_axes": [1, 2, 3], "principal_inertia": [1, 1, 1], "delta": 0}', "mass"),
        ('{"format": "rattlejax.body", "version": 2, "mass": 1}', "version 2"),
        ('{"format": "something.else", "mass": 1}', "not a body file"),
        ("mass = 1", "not valid JSON"),
        (b"\x89PNG\r\n\x1a\n\xff\xfe", "not a JSON text file"),
    ],
)
def test_bad_files_name_the_file(tmp_path, content, match):
    path = tmp_path / "bad.json"
    (path.write_bytes if isinstance(content, bytes) else path.write_text)(content)
    with pytest.raises(ValueError, match=match) as e:
        rj.load_body(path)
    assert "bad.json" in str(e.value)


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(ValueError, match="nope.json.*does not exist"):
        rj.load_body(tmp_path / "nope.json")
    with pytest.raises(ValueError, match="is a folder"):
        rj.load_body(tmp_path)


def test_one_body_only():
    batch = rj.Rattleback.solid_ellipsoid(np.full(2, 7e-4), np.tile([0.047, 0.0104, 0.00997], (2, 1)), 0.16)
    with pytest.raises(ValueError, match="single body"):
        rj.body_to_dict(batch)
    with pytest.raises(TypeError, match="Rattleback"):
        rj.body_to_dict({"mass": 1.0})
