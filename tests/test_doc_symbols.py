"""Averages written <x_min>, <S> in Markdown are HTML tags to a browser: the docs write them ⟨x_min⟩ outside
code (tools/fix_doc_symbols.py; the rendered site is checked by tests/test_docs_site.py)."""
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from fix_doc_symbols import fix_text  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def test_symbols_outside_code_are_rewritten_and_code_is_left_alone():
    text = "| <x_min> | `<x_min>` | P(<x_min>) |\n```\nprint('<x_min>')\n```\n``<S>`` and <S²> but <name>"
    assert fix_text(text) == "| ⟨x_min⟩ | `<x_min>` | P(⟨x_min⟩) |\n```\nprint('<x_min>')\n```\n``<S>`` and ⟨S²⟩ but <name>"
    assert fix_text(fix_text(text)) == fix_text(text)


def test_every_page_is_written_with_the_symbols_a_browser_shows():
    pages = [*map(str, (ROOT / "docs").glob("*.md")), *map(str, (ROOT / "docs" / "figures").glob("*.md")),
             str(ROOT / "README.md"), str(ROOT / "CHANGELOG.md")]
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "fix_doc_symbols.py"), "--check", *pages],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout
