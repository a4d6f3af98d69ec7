"""mkdocs hooks for the reference site (`make docs`).

The site is built from files that live where a reader of the repository expects them:
README.md is the home page, the notebooks stay in notebooks/, and BENCHMARKS.md,
CHANGELOG.md, CITATION.cff and LICENSE stay at the top. They are added to the site here
rather than copied into docs/, and links between them, written for a reader of the
repository, are rewritten to the site's layout.
"""

from __future__ import annotations

import posixpath
import re
from pathlib import Path

from mkdocs.plugins import event_priority
from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parent.parent

# repository path -> site path, for files outside docs/
_PAGES = {"README.md": "index.md", "BENCHMARKS.md": "BENCHMARKS.md", "CHANGELOG.md": "CHANGELOG.md"}
_STATIC = ("LICENSE", "CITATION.cff")
_LINK = re.compile(r"(\]\()([^)\s#]+)([^)]*\))")


def _notebooks():
    return sorted((ROOT / "notebooks").glob("*.ipynb"))


def _site_path(repo_path: str) -> str | None:
    """Where a repository file is on the site, or None if it is not on the site."""
    if repo_path.startswith("docs/"):
        return repo_path[len("docs/") :]
    if repo_path in _PAGES:
        return _PAGES[repo_path]
    if repo_path in _STATIC or (repo_path.startswith("notebooks/") and repo_path.endswith(".ipynb")):
        return repo_path
    return None


def _rewrite_links(markdown: str, repo_dir: str, site_dir: str) -> str:
    """Rewrite relative links written from `repo_dir` (the file's folder in the repository)
    for a page whose folder on the site is `site_dir`."""

    def sub(m):
        target = m.group(2)
        if "://" in target or target.startswith(("/", "mailto:")):
            return m.group(0)
        repo_target = posixpath.normpath(posixpath.join(repo_dir, target))
        site_target = _site_path(repo_target)
        if site_target is None:
            return m.group(0)
        return m.group(1) + posixpath.relpath(site_target, site_dir or ".") + m.group(3)

    return _LINK.sub(sub, markdown)


def _nav_paths(items) -> set[str]:
    paths = set()
    for item in items:
        value = next(iter(item.values())) if isinstance(item, dict) else item
        paths |= _nav_paths(value) if isinstance(value, list) else {value}
    return paths


def on_config(config):
    """Pages of docs/ that the nav in mkdocs.yml does not list yet join its "Guide" section
    (titled by their first heading), so a new page is never left out of the site."""
    nav = config["nav"]
    listed = _nav_paths(nav)
    extra = sorted(p.name for p in (ROOT / "docs").glob("*.md") if p.name not in listed and p.name != "index.md")
    for item in nav:
        if isinstance(item, dict) and "Guide" in item:
            item["Guide"].extend(extra)
    return config


@event_priority(100)  # before mkdocs-jupyter turns notebooks into pages
def on_files(files, config):
    for repo_path, site_path in _PAGES.items():
        if (ROOT / repo_path).exists():
            files.append(File.generated(config, site_path, abs_src_path=str(ROOT / repo_path)))
    for name in _STATIC:
        files.append(File.generated(config, name, abs_src_path=str(ROOT / name)))
    for nb in _notebooks():
        files.append(
            File(
                f"notebooks/{nb.name}",
                src_dir=str(ROOT),
                dest_dir=config["site_dir"],
                use_directory_urls=config["use_directory_urls"],
            )
        )
    return files


def on_page_markdown(markdown, page, config, files):
    src = Path(page.file.abs_src_path).resolve()
    repo_dir = posixpath.dirname(src.relative_to(ROOT).as_posix())
    site_dir = posixpath.dirname(page.file.src_uri)
    return _rewrite_links(markdown, repo_dir, site_dir)
