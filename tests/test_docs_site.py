"""The documentation site stays complete: every public module of ismc is rendered by an API page,
every page is in the navigation, the CLI reference is what the parsers say now, and no file
cites a path outside the repository.

Static checks (no simulation, no mkdocs build): `make docs` (mkdocs --strict) is the build's
own test.
"""
from __future__ import annotations

import importlib.util
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

import ismc

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
MKDOCS = ROOT / "mkdocs.yml"
# the `::: module` directive of mkdocstrings, at the start of a line
DIRECTIVE = re.compile(r"^:::\s+([\w.]+)\s*$", re.M)


def public_modules() -> list[str]:
    """Every module and package of ismc whose dotted name has no part with a leading underscore."""
    names = ["ismc"]
    for info in pkgutil.walk_packages(ismc.__path__, prefix="ismc."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return sorted(names)


def rendered_modules() -> dict[str, Path]:
    """module -> the docs/api page whose `::: module` directive renders it."""
    out = {}
    for page in sorted((DOCS / "api").glob("*.md")):
        for name in DIRECTIVE.findall(page.read_text(encoding="utf-8")):
            out.setdefault(name, page)
    return out


def nav_pages() -> list[str]:
    """The .md paths of mkdocs.yml's nav (its lines `- Title: page.md` or `- page.md`)."""
    text = MKDOCS.read_text(encoding="utf-8")
    nav = text.split("\nnav:\n", 1)[1].split("\n\n", 1)[0]
    return re.findall(r"^\s*-\s+(?:[^:\n]+:\s+)?(\S+\.md)\s*$", nav, re.M)


def test_public_modules_are_found():
    """The walk sees the package as it is (guards the test below against an empty walk)."""
    names = public_modules()
    for expected in ("ismc.control.laws.pid", "ismc.experiments.experiment", "ismc.plants.mujoco_koala",
                     "ismc.simulation.kernel.loop", "ismc.schema"):
        assert expected in names
    assert not [n for n in names if "._" in n]


def _page_for(module: str) -> str:
    """The API page a module belongs on: its package's (docs/api/<second part>.md)."""
    parts = module.split(".")
    if len(parts) == 1 or not (DOCS / "api" / f"{parts[1]}.md").exists():
        return "docs/api/index.md"
    return f"docs/api/{parts[1]}.md"


def test_every_public_module_is_on_an_api_page():
    """A new public module fails here until a page renders it; the message says where to add it."""
    rendered = rendered_modules()
    missing = [m for m in public_modules() if m not in rendered]
    assert not missing, "public modules on no API page:\n" + "\n".join(
        f"  {m}: add `::: {m}` to {_page_for(m)}" for m in missing)


def test_every_directive_names_a_module_that_exists():
    """A renamed or deleted module fails here, not only in the strict build."""
    stale = [(name, page.name) for name, page in rendered_modules().items()
             if importlib.util.find_spec(name) is None]
    assert not stale, stale


def test_every_page_is_in_the_nav_and_every_nav_entry_exists():
    nav = nav_pages()
    assert "index.md" in nav and "api/index.md" in nav and "cli.md" in nav
    pages = sorted(str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md"))
    assert sorted(set(nav)) == pages, (set(pages) - set(nav), set(nav) - set(pages))
    assert len(nav) == len(set(nav)), "a page twice in the nav"


def test_the_cli_reference_is_what_the_parsers_say_now():
    """docs/cli.md equals what docs/make_cli.py writes from the parsers (run it after changing an option)."""
    proc = subprocess.run([sys.executable, str(DOCS / "make_cli.py"), "--check"], capture_output=True,
                          text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_the_cli_reference_has_every_subcommand_and_option():
    """Every subcommand has its section and every option of it is listed, with its default."""
    sys.path.insert(0, str(DOCS))
    try:
        import make_cli
    finally:
        sys.path.remove(str(DOCS))
    text = (DOCS / "cli.md").read_text(encoding="utf-8")
    root = make_cli._builtin_parser()
    sub = make_cli._subparsers(root)
    assert set(sub.choices) >= {"simulate", "reproduce", "batch", "compare", "tune", "run", "drive",
                                "koala-emulator", "plot", "report", "verify", "identify", "precompile"}
    sections = re.split(r"^## ", text, flags=re.M)
    by_name = {s.split("\n", 1)[0].strip(): s for s in sections[1:]}
    for name, parser in sub.choices.items():
        section = by_name[f"ismc {name}"]
        for action in parser._actions:
            for flag in action.option_strings:
                if flag not in ("-h", "--help"):
                    assert f"`{flag}" in section or f", {flag}" in section, (name, flag)
    # a default the help does not state is on the page: `ismc batch --record` keeps 0 runs' series
    assert "- `--record K` (default `0`)" in by_name["ismc batch"]
    assert "(required)" in by_name["ismc drive"].split("`--port PORT`", 1)[1].split("\n", 1)[0]


# the workspace's notes, and an absolute /work/ path (not a repository path ending in work/, as
# the mutation tool's `.mutation/work/`)
@pytest.mark.parametrize("needle", [r"\.\./shared", r"(?<![\w.])/work/"])
def test_no_path_outside_the_repository_is_cited(needle):
    """The repository is what a clone has: no file cites the workspace around it."""
    pattern = re.compile(needle)
    tracked = subprocess.run(["git", "ls-files"], capture_output=True, text=True, cwd=ROOT, check=True).stdout.split()
    this = Path(__file__).relative_to(ROOT).as_posix()
    hits = []
    for rel in tracked:
        path = ROOT / rel
        if rel == this or path.suffix not in {".py", ".md", ".toml", ".yml", ".yaml", ".txt", ".cfg", ".json", ""}:
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue
        hits += [f"{rel}:{i}" for i, line in enumerate(text.splitlines(), 1) if pattern.search(line)]
    assert not hits, hits
