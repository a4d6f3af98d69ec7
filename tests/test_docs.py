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


# The built reference site: `mkdocs build --strict`, once, into a scratch folder (needs the docs extra).
# The browser test drives Chromium (Debian's package `chromium`, as .ci/run installs it) with Playwright
# (docs extra) over file:// URLs, as a reader opens the site without a network.


@pytest.fixture(scope="module")
def built_site(tmp_path_factory):
    import os
    import subprocess
    import sys

    pytest.importorskip("mkdocs", reason="the docs extra is not installed (pip install -e '.[docs]')")
    site = tmp_path_factory.mktemp("site")
    r = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    return site


def _site_pages(site: pathlib.Path) -> list[pathlib.Path]:
    # 404.html is served by a web server for any missing address, so its links are absolute
    return [p for p in sorted(site.rglob("*.html")) if p.name != "404.html"]


def test_site_links_resolve_from_the_file_system(built_site):
    """Every relative link and asset of the built site names a file, not a folder: opened from
    file://, a folder shows a directory listing instead of the page."""
    from urllib.parse import unquote

    bad = []
    for page in _site_pages(built_site):
        for url in re.findall(r"""(?:href|src)=["']([^"'#?]+)""", page.read_text()):
            if re.match(r"[a-z][a-z0-9+.-]*:", url):  # https:, mailto:, data:, ...
                continue
            target = (page.parent / unquote(url)).resolve()
            if not target.is_file():
                bad.append(f"{page.relative_to(built_site)}: {url}")
    assert not bad, "\n".join(sorted(set(bad)))


def test_site_tables_keep_their_math(built_site):
    """No table cell shows a raw `$`: a `|` inside `$...$` (write `\\lvert x \\rvert`) splits the
    Markdown table row, and the cell keeps half a formula."""
    broken = []
    for page in _site_pages(built_site):
        if page.parent.name == "notebooks":  # Jupyter's own tables: no Markdown table syntax
            continue
        for cell in re.findall(r"<t[dh][^>]*>(.*?)</t[dh]>", page.read_text(), re.DOTALL):
            if "$" in re.sub(r"<code>.*?</code>", "", cell, flags=re.DOTALL):
                broken.append(f"{page.relative_to(built_site)}: {cell.strip()[:120]}")
    assert not broken, "\n".join(broken)


_BROWSER_ARGS = [  # quiet on a machine without a network: no background connections
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@pytest.fixture(scope="module")
def browser():
    import shutil

    sync_api = pytest.importorskip("playwright.sync_api", reason="Playwright is not installed (docs extra)")
    binary = next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)
    with sync_api.sync_playwright() as p:
        try:
            b = p.chromium.launch(executable_path=binary, args=_BROWSER_ARGS)
        except sync_api.Error as e:  # no system Chromium and no Playwright-installed one
            pytest.skip(f"no Chromium to run (apt-get install chromium): {str(e).splitlines()[0]}")
        yield b
        b.close()


# (page, CSS selector of its math sources, how many at least): a guide page (arithmatex) and a
# notebook page (Jupyter's $...$ in markdown cells)
_MATH_PAGES = [
    ("accuracy.html", ".arithmatex", 20),
    ("notebooks/identify_motion.html", ".jp-MarkdownOutput", 10),
]


@pytest.mark.parametrize("page,sources,at_least", _MATH_PAGES, ids=[p for p, _, _ in _MATH_PAGES])
def test_site_math_renders_offline_in_a_browser(built_site, browser, page, sources, at_least):
    """Opened from file:// without a network, the page's math is typeset by the site's own
    MathJax, in its own fonts: no raw TeX is left, every formula has a size, none is an error,
    and nothing is asked of the network (the theme's web font is off: `font: false`)."""
    tab = browser.new_page()
    errors, remote = [], []
    tab.on("pageerror", lambda e: errors.append(str(e)))
    tab.on("request", lambda r: remote.append(r.url) if not r.url.startswith("file:") else None)
    tab.goto((built_site / page).as_uri())
    tab.wait_for_function("() => window.MathJax && MathJax.startup && MathJax.startup.promise")
    tab.evaluate("() => MathJax.startup.promise")
    tab.evaluate("() => document.fonts.ready.then(() => null)")
    math = tab.evaluate(
        r"""(sources) => {
        const raw = [];
        for (const el of document.querySelectorAll(sources)) {
          const walk = document.createTreeWalker(el, NodeFilter.SHOW_TEXT);
          for (let n = walk.nextNode(); n; n = walk.nextNode()) {
            if (n.parentElement.closest("mjx-container, code, pre")) continue;
            if (/\$|\\\(|\\\[/.test(n.textContent)) raw.push(n.textContent.trim().slice(0, 80));
          }
        }
        const boxes = [...document.querySelectorAll("mjx-container")];
        return {
          rendered: boxes.length,
          empty: boxes.filter((b) => b.checkVisibility() && b.getBoundingClientRect().width === 0).length,
          errors: document.querySelectorAll("mjx-merror").length,
          raw,
          fonts: [...document.fonts].filter((f) => f.family === "MJXTEX-I").map((f) => f.status),
        };
      }""",
        sources,
    )
    tab.close()
    print(f"{page}: {math['rendered']} formulas rendered")
    assert math["rendered"] >= at_least, math
    assert not math["raw"], f"TeX left untypeset: {math['raw']}"
    assert math["empty"] == 0 and math["errors"] == 0, math
    assert math["fonts"] == ["loaded"], f"MathJax's math italic font did not load: {math['fonts']}"
    assert not errors, errors
    assert not remote, remote


def test_site_search_and_navigation_work_offline(built_site, browser):
    """From file://, the search box finds pages (the offline index and worker shim), and a
    navigation link opens the page itself."""
    tab = browser.new_page()
    tab.goto((built_site / "accuracy.html").as_uri())
    tab.locator("input.md-search__input").focus()
    tab.keyboard.type("Lyapunov")
    tab.wait_for_selector(".md-search-result__item", state="attached")
    assert tab.locator(".md-search-result__item").count() >= 1
    tab.goto((built_site / "accuracy.html").as_uri())
    tab.locator("nav.md-nav--primary a.md-nav__link[href='sweeps.html']").click()
    tab.wait_for_url("**/sweeps.html")
    assert tab.locator("article h1").first.inner_text().startswith("Sweeps")
    tab.close()
