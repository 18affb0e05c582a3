"""The repository stands alone and documents itself: it cites only its own files, and every public
definition has a docstring whose first line is one complete sentence."""
import ast
import re
from pathlib import Path

ROOT = Path(__file__).parent.parent
SKIP_DIRS = {".git", ".venv", "venv", "runs", "site", "build", "dist", "__pycache__", ".hypothesis",
             ".pytest_cache", ".ipynb_checkpoints"}
TEXT = {".py", ".md", ".yaml", ".yml", ".toml", ".cff", ".ipynb", ".txt", ".cfg"}

# references to documents that are not in the repository, or to an issue tracker
FOREIGN = re.compile(r"PHYSICS\.md|DESIGN\.md|\.\./shared|/work/shared|\bissues? #?\d+|§|(?<![\w&/])#\d+\b")


def repo_files():
    """Every text file of the repository (what a fresh clone holds), this test excluded."""
    for p in sorted(ROOT.rglob("*")):
        rel = p.relative_to(ROOT)
        if any(part in SKIP_DIRS or part.endswith(".egg-info") for part in rel.parts):
            continue
        if p.is_file() and p.suffix in TEXT and p != Path(__file__):
            yield p


def test_the_repository_cites_only_itself():
    bad = []
    for p in repo_files():
        for n, line in enumerate(p.read_text(errors="replace").splitlines(), 1):
            m = FOREIGN.search(line)
            if m:
                bad.append(f"{p.relative_to(ROOT)}:{n}: {m.group(0)!r} in {line.strip()[:100]}")
    assert not bad, "references outside the repository:\n" + "\n".join(bad)


def test_repository_paths_cited_in_docs_exist():
    """Every `docs/…`, `configs/…`, `epframework/…` path cited in backquotes in the docs exists."""
    pat = re.compile(r"`((?:docs|configs|epframework|plugins|tests|benchmarks|tools)/[\w./-]+)`")
    missing = []
    for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for path in pat.findall(p.read_text()):
            path = path.rstrip(".")
            if any(c in path for c in "*{"):
                continue
            if not (ROOT / path).exists():
                missing.append(f"{p.relative_to(ROOT)}: {path}")
    assert not missing, "cited paths that do not exist:\n" + "\n".join(missing)


def _public_defs(tree):
    """(name, node) of the public classes, functions and methods of a module."""
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and not node.name.startswith("_"):
            yield node.name, node
            if isinstance(node, ast.ClassDef):
                for sub in node.body:
                    if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef)) and not sub.name.startswith("_"):
                        yield f"{node.name}.{sub.name}", sub


def first_line_problem(node) -> str | None:
    """Why the first docstring line of ``node`` is not one complete sentence (None when it is)."""
    doc = ast.get_docstring(node)
    if not doc:
        return "no docstring"
    para = doc.strip().split("\n\n")[0]
    first = " ".join(para.split())
    if not first[0].isupper() and not first.startswith(("``", "`", "x_min", "<")):
        return f"does not start a sentence: {first[:60]!r}"
    if not re.search(r"[.!?:)]$|\.\)?$", first):
        return f"first paragraph is not a complete sentence: {first[-60:]!r}"
    return None


def test_every_public_definition_has_a_one_sentence_docstring():
    """Modules, classes, functions and methods of the core and the built-in plugins (``ep plugins`` and
    the API reference show the first line)."""
    bad = []
    for base in ("epframework", "plugins/ep_plugins"):
        for p in sorted((ROOT / base).rglob("*.py")):
            tree = ast.parse(p.read_text())
            rel = p.relative_to(ROOT)
            if ast.get_docstring(tree) is None:
                bad.append(f"{rel}: module: no docstring")
            for name, node in _public_defs(tree):
                why = first_line_problem(node)
                if why:
                    bad.append(f"{rel}:{node.lineno}: {name}: {why}")
    assert not bad, f"{len(bad)} public definitions without a one-sentence docstring:\n" + "\n".join(bad)


def test_every_docs_page_is_in_the_site_navigation():
    """``mkdocs.yml`` lists every page of docs/ (CI builds the site with ``mkdocs build --strict``)."""
    import yaml

    cfg = yaml.safe_load((ROOT / "mkdocs.yml").read_text())

    def pages(nav):
        for item in nav:
            for v in item.values():
                yield from (pages(v) if isinstance(v, list) else [v])

    listed = set(pages(cfg["nav"]))
    present = {p.name for p in (ROOT / "docs").glob("*.md")}
    assert present <= listed, f"docs pages missing from mkdocs.yml's nav: {sorted(present - listed)}"
    assert {p for p in listed if not (ROOT / "docs" / p).exists()} == set()


def test_the_committed_run_records_are_not_ignored_by_git():
    """``collect_paper_summary.py --records`` writes the run records that are committed with a campaign's
    summary; a ``.gitignore`` pattern (``runs/``, ``*.json``) that matched their directory would drop them."""
    import shutil
    import subprocess

    import pytest

    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    probe = "docs/figures/records/some_campaign_paper/shape8x8_seed1.run.json"
    r = subprocess.run(["git", "check-ignore", "-q", "--no-index", probe], cwd=ROOT)
    assert r.returncode == 1, f"{probe} is ignored by git"
