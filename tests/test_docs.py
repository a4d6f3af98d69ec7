"""Every ```python block of README.md and docs/*.md runs as pasted, and the API reference
covers every public name.

The blocks of one file run in order in one namespace (a later block may use names an
earlier one defined), from a scratch folder that sees the repository's docs/ (for the
example data), so files the examples write land there.
"""

import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
DOC_FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
_BLOCK = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)


def python_blocks(text: str) -> list[str]:
    """The ```python blocks of a Markdown text, in order (other languages are skipped)."""
    return [m.group(1) for m in _BLOCK.finditer(text)]


def test_python_blocks_are_found():
    text = "a\n```python\nx = 1\n```\n```bash\nls\n```\n```python\ny = x + 1\n```\n"
    assert python_blocks(text) == ["x = 1\n", "y = x + 1\n"]


FILES_WITH_CODE = [p for p in DOC_FILES if python_blocks(p.read_text())]


@pytest.mark.slow
@pytest.mark.parametrize("path", FILES_WITH_CODE, ids=[p.relative_to(ROOT).as_posix() for p in FILES_WITH_CODE])
def test_doc_blocks_run(path, tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")  # the test's own choice: examples may plot
    (tmp_path / "docs").symlink_to(ROOT / "docs")
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": "__main__"}
    for i, block in enumerate(python_blocks(path.read_text())):
        code = compile(block, f"{path.relative_to(ROOT)} (python block {i + 1})", "exec")
        exec(code, namespace)  # noqa: S102  (running the documented examples is the test)


def _reference_names() -> set[str]:
    names = set()
    for page in (ROOT / "docs" / "reference").glob("*.md"):
        names |= set(re.findall(r"^::: rattlejax\.(\w+)\s*$", page.read_text(), re.MULTILINE))
    return names


def test_reference_covers_public_api():
    """Every name in `rattlejax.__all__` has a `::: rattlejax.NAME` entry in docs/reference/,
    and every entry names a public object."""
    import rattlejax

    public = set(rattlejax.__all__)
    documented = _reference_names()
    assert not public - documented, f"missing from docs/reference/: {sorted(public - documented)}"
    assert not documented - public, f"not public names: {sorted(documented - public)}"


# pages for contributors, which name the private modules on purpose
CONTRIBUTOR_PAGES = {"architecture.md"}


def test_docs_teach_public_names_only():
    """No page for users tells them to import or call a private module (`rattlejax._x`)."""
    offenders = []
    pages = [p for p in DOC_FILES if p.name not in CONTRIBUTOR_PAGES]
    for path in [*pages, *sorted((ROOT / "docs" / "reference").glob("*.md"))]:
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if re.search(r"rattlejax\._\w|from \._", line):
                offenders.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not offenders, "\n".join(offenders)


@pytest.mark.slow
def test_the_readme_quotes_what_its_harvest_command_prints():
    """The README's harvester numbers (power, load, window) are what the command it names
    prints today: run `rattlejax harvest --freq 19 --accel 3` and compare."""
    import subprocess
    import sys

    text = " ".join((ROOT / "README.md").read_text().split())
    m = re.search(
        r"`rattlejax harvest --freq 19 --accel 3` finds the best load\. .*? delivers about ([\d.]+) uW at "
        r"`c_e ~ ([\d.e+-]+) N m s` \(averaged over (\d+)-(\d+) s",
        text,
    )
    assert m, "the README's harvester sentence changed: update this test with it"
    quoted_uw, quoted_ce, ta, tb = float(m[1]), float(m[2]), m[3], m[4]
    r = subprocess.run(
        [sys.executable, "-m", "rattlejax", "harvest", "--freq", "19", "--accel", "3"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    w = re.search(r"window \[([\d.]+), ([\d.]+)\] s", r.stdout)
    p = re.search(r"optimal load c_e = ([\d.e+-]+) N m s -> mean power ([\d.]+) uW", r.stdout)
    assert w and p, r.stdout
    assert (w[1], w[2]) == (ta, tb)
    assert float(p[1]) == pytest.approx(quoted_ce, rel=0.02)
    assert float(p[2]) == pytest.approx(quoted_uw, rel=0.05)
