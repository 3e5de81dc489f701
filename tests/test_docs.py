"""The documentation: it is all in the repository, the site lists every page, and the pages
name things that exist in the code.

The site itself is built in strict mode by the test command (``make test`` runs ``make
docs-check``, ``mkdocs build --strict``), which fails on a broken link or anchor; these tests
check what a link checker cannot: that no project file points outside the repository, and that
the facts the pages quote (module paths, dotted names, env ids, commands, plugin options and
env variables) are those of the code.
"""

from __future__ import annotations

import importlib
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"

# Spelled in two pieces so that this file does not match itself.
OUTSIDE_REFERENCES = ("DESIGN" + ".md", "../" + "shared")

# Folders that are not project files (build outputs, caches, run directories).
_NOT_PROJECT = {
    ".git", ".venv", "venv", "site", "build", "dist", "runs", "__pycache__", ".pytest_cache",
    ".ruff_cache", ".hypothesis", ".mypy_cache", "node_modules",
}


def _project_files() -> list[Path]:
    """Files of the project: what git tracks plus new files it does not ignore; without git
    (an unpacked sdist), every file outside build outputs and caches."""
    git = shutil.which("git")
    if git is not None and (ROOT / ".git").exists():
        out = subprocess.run(
            [git, "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
            cwd=ROOT, capture_output=True, check=True,
        ).stdout.decode("utf-8", "surrogateescape")
        return [ROOT / p for p in out.split("\0") if p and (ROOT / p).is_file()]
    return [
        p for p in ROOT.rglob("*")
        if p.is_file()
        and not any(part in _NOT_PROJECT or part.endswith(".egg-info")
                    for part in p.relative_to(ROOT).parts)
    ]


def _text(path: Path) -> str | None:
    data = path.read_bytes()
    if b"\0" in data:
        return None  # binary (images, zip files)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


def test_no_project_file_refers_to_a_document_outside_the_repository() -> None:
    hits = []
    for path in _project_files():
        text = _text(path)
        if text is None:
            continue
        for lineno, line in enumerate(text.splitlines(), 1):
            if any(ref in line for ref in OUTSIDE_REFERENCES):
                hits.append(f"{path.relative_to(ROOT)}:{lineno}: {line.strip()[:100]}")
    assert not hits, (
        "project files must not cite documents outside the repository (say it in docs/ "
        "instead):\n" + "\n".join(hits)
    )


def test_the_outside_reference_check_finds_a_citation(tmp_path: Path) -> None:
    sample = tmp_path / "module.py"
    sample.write_text('"""The grid (see ' + OUTSIDE_REFERENCES[0] + ' §3)."""\n', encoding="utf-8")
    text = _text(sample)
    assert text is not None and any(ref in text for ref in OUTSIDE_REFERENCES)
    assert _text(ROOT / "experts" / "indoor" / "expert.zip") is None  # binary files are skipped


# --------------------------------------------------------------------------- the site
def _config() -> dict[str, Any]:
    with open(ROOT / "mkdocs.yml", encoding="utf-8") as f:
        return yaml.safe_load(f)


def _nav_files(nav: Any) -> list[str]:
    if isinstance(nav, str):
        return [nav]
    if isinstance(nav, list):
        return [f for item in nav for f in _nav_files(item)]
    if isinstance(nav, dict):
        return [f for value in nav.values() for f in _nav_files(value)]
    raise AssertionError(f"unexpected nav entry {nav!r} in mkdocs.yml")


def _pages() -> dict[str, str]:
    return {p.relative_to(DOCS).as_posix(): p.read_text(encoding="utf-8")
            for p in sorted(DOCS.rglob("*.md"))}


def test_nav_lists_every_page_once_and_only_pages_that_exist() -> None:
    config = _config()
    assert config.get("docs_dir", "docs") == "docs"
    assert config.get("strict") is True
    nav = _nav_files(config["nav"])
    duplicates = sorted({f for f in nav if nav.count(f) > 1})
    assert not duplicates, f"pages listed twice in mkdocs.yml's nav: {duplicates}"
    pages = set(_pages())
    assert sorted(pages - set(nav)) == [], "pages in docs/ missing from mkdocs.yml's nav"
    assert sorted(set(nav) - pages) == [], "mkdocs.yml's nav lists pages docs/ lacks"


def test_the_docs_site_has_the_pages_users_need() -> None:
    pages = _pages()
    for page in ("index.md", "architecture.md", "plugins.md", "fixing.md", "distillation.md",
                 "tree.md", "cli.md", "reproductions.md"):
        assert page in pages, page


def test_every_registered_env_has_a_page() -> None:
    from msviper_gym.registration import load_registry

    titles = {text.splitlines()[0] for name, text in _pages().items() if name.startswith("envs/")}
    for record in load_registry():
        assert f"# {record.id}" in titles, f"no page docs/envs/*.md titled {record.id!r}"


# --------------------------------------------------------------------------- facts
def _code_spans(text: str) -> set[str]:
    return set(re.findall(r"`([^`\n]+)`", text))


def _resolve(dotted: str) -> Any:
    """Import the longest module prefix of ``dotted`` and get the rest as attributes."""
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ModuleNotFoundError:
            continue
        for attr in parts[k:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(dotted)


def test_dotted_names_in_the_docs_exist() -> None:
    missing = []
    for page, text in _pages().items():
        for span in sorted(_code_spans(text)):
            if re.fullmatch(r"msviper_gym(\.[A-Za-z_]\w*)+", span):
                try:
                    _resolve(span)
                except (ImportError, AttributeError) as exc:
                    missing.append(f"{page}: {span} ({type(exc).__name__}: {exc})")
    assert not missing, "names the docs quote that the code lacks:\n" + "\n".join(missing)


def test_repository_paths_in_the_docs_exist() -> None:
    top = ("msviper_gym/", "tests/", "benchmarks/", "envs/", "experts/", "plugins/", "reports/",
           "specs/")
    missing = []
    for page, text in _pages().items():
        for span in sorted(_code_spans(text)):
            words = span.split()
            if len(words) != 1 or not span.startswith(top) or re.search(r"[<>*{}]", span):
                continue
            if not (ROOT / span).exists():
                missing.append(f"{page}: {span}")
    assert not missing, "paths the docs quote that the repository lacks:\n" + "\n".join(missing)


def test_cli_page_names_every_command() -> None:
    import argparse

    from msviper_gym.cli import build_parser

    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    text = _pages()["cli.md"]
    for name in commands.choices:
        assert f"msviper {name}" in text, f"docs/cli.md does not mention `msviper {name}`"


def test_plugin_guide_names_the_env_variables_and_the_values_that_count() -> None:
    from msviper_gym import plugins

    text = _pages()["plugins.md"]
    assert plugins.ENV_DISABLE_AUTOLOAD in text
    assert plugins.ENV_BLOCK in text
    for group in plugins.GROUPS.values():
        assert group in text
    for value in getattr(plugins, "AUTOLOAD_OFF_VALUES", ("1", "true", "yes", "on")):
        assert f"`{value}`" in text, f"docs/plugins.md does not list autoload value {value!r}"


def _shown(value: Any) -> str:
    return f"`{value!r}`".replace("'", '"')


@pytest.mark.parametrize("kind", ["detector", "modifier"])
def test_fixing_page_lists_every_builtin_option_with_its_default(kind: str) -> None:
    from msviper_gym.plugins import plugin_registry

    text = _pages()["fixing.md"]
    infos = [i for i in plugin_registry().infos(kind) if i.builtin and i.loaded]
    assert infos, f"no built-in {kind} loaded"
    for info in infos:
        assert f"`{info.name}`" in text, f"docs/fixing.md does not name {kind} {info.name!r}"
        for option, default in dict(getattr(info.plugin, "options", {}) or {}).items():
            assert f"`{option}`" in text, f"{kind} {info.name!r}: option {option!r} undocumented"
            if not callable(default):
                assert _shown(default) in text, (
                    f"{kind} {info.name!r}: default {default!r} of {option!r} not in docs/fixing.md"
                )


def test_plugin_guide_lists_every_target_metric() -> None:
    from msviper_gym.metrics import TARGET_METRICS

    text = _pages()["plugins.md"]
    for metric in TARGET_METRICS:
        assert f"`{metric}`" in text, f"docs/plugins.md does not list target metric {metric!r}"


# --------------------------------------------------------------------------- the strict build
def _docs_check_command() -> list[str]:
    """The mkdocs command of the Makefile's ``docs-check`` target (what ``make test`` runs)."""
    lines = (ROOT / "Makefile").read_text(encoding="utf-8").splitlines()
    start = lines.index(next(ln for ln in lines if ln.startswith("docs-check:")))
    recipe = next(ln for ln in lines[start + 1:] if ln.startswith("\t"))
    words = recipe.split()
    return words[words.index(next(w for w in words if w.endswith("mkdocs"))) + 1:]


def test_make_test_builds_the_docs_strictly_and_loudly() -> None:
    lines = (ROOT / "Makefile").read_text(encoding="utf-8").splitlines()
    test_target = next(ln for ln in lines if ln.startswith("test:"))
    assert "docs-check" in test_target.split(":", 1)[1].split()
    args = _docs_check_command()
    assert args[0] == "build" and "--strict" in args
    # mkdocs counts only the warnings it logs: a quiet strict build passes a broken link
    assert "--quiet" not in args and "-q" not in args


def test_the_docs_check_fails_on_a_broken_link(tmp_path: Path) -> None:
    pytest.importorskip("material")
    config = _config()
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "index.md").write_text("# Home\n\nSee [the missing page](missing.md).\n", "utf-8")
    config.update(docs_dir=str(docs), nav=[{"Home": "index.md"}], site_dir=str(tmp_path / "site"))
    (tmp_path / "mkdocs.yml").write_text(yaml.safe_dump(config), encoding="utf-8")
    args = [a for a in _docs_check_command() if not a.startswith("--site-dir") and a != "site"]
    run = subprocess.run(
        [sys.executable, "-m", "mkdocs", *args, "-f", str(tmp_path / "mkdocs.yml")],
        capture_output=True, text=True, env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert run.returncode != 0, run.stdout + run.stderr
    assert "missing.md" in run.stdout + run.stderr
