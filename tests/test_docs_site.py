"""The documentation site renders every symbol it writes: no text of a page is read by the browser as
an unknown HTML tag (``<x_min>`` outside a code span vanished from every table that named it)."""
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
HTML5 = set("""a abbr address area article aside audio b base bdi bdo blockquote body br button canvas caption
cite code col colgroup data datalist dd del details dfn dialog div dl dt em embed fieldset figcaption figure
footer form h1 h2 h3 h4 h5 h6 head header hgroup hr html i iframe img input ins kbd label legend li link main
map mark menu meta meter nav noscript object ol optgroup option output p param picture pre progress q rp rt
ruby s samp script search section select slot small source span strong style sub summary sup table tbody td
template textarea tfoot th thead time title tr track u ul var video wbr svg path g circle rect line polyline
polygon defs use symbol clippath lineargradient stop mask text tspan ellipse""".split())


class _Tags(HTMLParser):
    def __init__(self):
        super().__init__()
        self.unknown: list[str] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        if tag not in HTML5:
            self.unknown.append(tag)

    def handle_data(self, data):
        self.text.append(data)


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    if shutil.which("mkdocs") is None and subprocess.run([sys.executable, "-m", "mkdocs", "--version"],
                                                         capture_output=True).returncode != 0:
        pytest.skip("mkdocs is not installed (pip install '.[docs]')")
    out = tmp_path_factory.mktemp("site")
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--site-dir", str(out), "-q"], cwd=ROOT,
                       capture_output=True, text=True, env={"NO_MKDOCS_2_WARNING": "1", **__import__("os").environ})
    assert r.returncode == 0, r.stderr[-2000:]
    return out


@pytest.mark.slow
def test_no_page_has_text_read_as_an_unknown_tag(site):
    bad = {}
    for page in sorted(site.rglob("index.html")):
        p = _Tags()
        p.feed(page.read_text(encoding="utf-8"))
        if p.unknown:
            bad[str(page.relative_to(site))] = sorted(set(p.unknown))
    assert not bad, bad


@pytest.mark.slow
def test_pages_that_name_x_min_show_it(site):
    for md in sorted((ROOT / "docs").glob("*.md")):
        if "x_min>" not in md.read_text(encoding="utf-8"):
            continue
        html = site / ("" if md.stem == "index" else md.stem) / "index.html"
        p = _Tags()
        p.feed(html.read_text(encoding="utf-8"))
        text = "".join(p.text)
        assert "⟨x_min⟩" in text or "<x_min>" in text, md.name
