"""The package namespace (rattlejax/__init__.py): lazy public names and float64 at import."""

import ast
import importlib.metadata
import os
import pathlib
import subprocess
import sys

import pytest

import rattlejax as rj

INIT = pathlib.Path(rj.__file__)


def test_every_public_name_resolves():
    assert len(rj.__all__) == len(set(rj.__all__))
    for name in rj.__all__:
        assert getattr(rj, name) is not None, name
        assert name in dir(rj)
    with pytest.raises(AttributeError, match="no attribute 'not_a_name'"):
        rj.not_a_name  # noqa: B018


def test_type_checking_imports_match_the_table():
    """The imports under `if typing.TYPE_CHECKING:` (read by pyright and the reference docs)
    name the same objects as the lazy table."""
    tree = ast.parse(INIT.read_text())
    block = next(n for n in tree.body if isinstance(n, ast.If) and "TYPE_CHECKING" in ast.unparse(n.test))
    seen = {}
    for node in ast.walk(block):
        if isinstance(node, ast.ImportFrom):
            for a in node.names:
                seen[a.asname or a.name] = f"{node.module}:{a.name}"
    table = {k: v if ":" in v else f"{v}:{k}" for k, v in rj._EXPORTS.items()}
    assert seen == table
    # and no eager import of a private module outside that block (it would load jax at import),
    # but the stdlib-only version
    eager = [ast.unparse(n) for n in tree.body if isinstance(n, ast.ImportFrom) and n.level > 0]
    assert eager == ["from ._version import __version__ as __version__"]


def test_version_from_metadata():
    assert rj.__version__ == importlib.metadata.version("rattlejax")


def _run(code, **env):
    e = {k: v for k, v in os.environ.items() if k not in ("JAX_ENABLE_X64", "RATTLEJAX_DISABLE_X64")}
    e.update(env)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=e, timeout=300)
    assert r.returncode == 0, r.stderr
    return r


_DTYPE = "import jax.numpy as jnp; print(jnp.zeros(1).dtype, jnp.asarray(1.0).dtype)"


def test_import_is_lazy_and_turns_on_float64():
    r = _run("import sys, rattlejax; print('jax' in sys.modules); " + _DTYPE)
    assert r.stdout.split() == ["False", "float64", "float64"]


def test_float64_when_jax_was_imported_first():
    r = _run("import jax, rattlejax; " + _DTYPE)
    assert r.stdout.split() == ["float64", "float64"]


def test_jax_enable_x64_zero_is_overridden_with_a_warning():
    r = _run("import rattlejax; " + _DTYPE, JAX_ENABLE_X64="0")
    assert r.stdout.split() == ["float64", "float64"]
    assert "RATTLEJAX_DISABLE_X64" in r.stderr


def test_opt_out_leaves_jax_alone_and_warns():
    r = _run("import rattlejax; " + _DTYPE, RATTLEJAX_DISABLE_X64="1")
    assert r.stdout.split() == ["float32", "float32"]
    assert "float32 is not supported" in r.stderr


@pytest.mark.parametrize(
    "code, devices",
    [
        ("import rattlejax, jax", 2),
        ("import jax, rattlejax", 2),  # the same devices whichever comes first
        ("import jax; jax.config.update('jax_num_cpu_devices', 3); import rattlejax", 3),  # the user's wins
        ("import jax; jax.numpy.zeros(1).block_until_ready(); import rattlejax", 1),  # JAX ran: kept
    ],
)
def test_cpu_devices_do_not_depend_on_the_import_order(code, devices):
    e = {k: v for k, v in os.environ.items() if k not in ("JAX_NUM_CPU_DEVICES", "XLA_FLAGS")}
    e["RATTLEJAX_CPU_DEVICES"] = "2"
    r = subprocess.run(
        [sys.executable, "-c", code + "; import jax; print(len(jax.devices()))"],
        capture_output=True,
        text=True,
        env=e,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert int(r.stdout.split()[-1]) == devices
