"""The package's version, from its installed metadata (stdlib-only, imports nothing else)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("rattlejax")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
    __version__ = "0.0.0"
