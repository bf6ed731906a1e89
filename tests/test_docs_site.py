"""The documentation site builds warning-free, links only to pages it has, and documents every public name.

One build, as the README gives it (``python -m sphinx -W --keep-going -b html docs OUT``, plus
``-E`` so that nothing is reused from an earlier build): nitpicky, so that a broken
cross-reference in a docstring or a page fails it, and with the gallery executed, so that a
failing example fails it too.
"""

from __future__ import annotations

import contextlib
import importlib.util
import inspect
import io
import re
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

import ftqp

pytest.importorskip("sphinx_gallery")  # the docs extra, part of the test extra

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("plot_*.py"))


class _Page(HTMLParser):
    """The ids a page defines and the links, images and scripts it points to."""

    def __init__(self):
        super().__init__()
        self.ids: set[str] = set()
        self.links: list[str] = []
        self.scripts: list[str] = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if attrs.get("id"):
            self.ids.add(attrs["id"])
        if tag == "a" and attrs.get("name"):
            self.ids.add(attrs["name"])
        for key in ("href", "src"):
            if attrs.get(key) and not (tag == "link" and attrs.get("rel") in ("preconnect", "canonical")):
                self.links.append(attrs[key])
        if tag == "script" and attrs.get("src"):
            self.scripts.append(attrs["src"])


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    return page


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    done = subprocess.run(
        [sys.executable, "-m", "sphinx", "-E", "-W", "--keep-going", "-q", "-b", "html", "docs", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=900,
    )
    assert done.returncode == 0, done.stderr[-4000:]
    assert "WARNING" not in done.stderr, done.stderr[-4000:]
    return out


def broken_links(site: Path) -> list[str]:
    """Every internal link of the built HTML whose file, or whose #fragment in that file, does not exist."""
    pages = {path: _parse(path) for path in site.rglob("*.html")}
    broken = []
    for path, page in pages.items():
        for link in page.links:
            parts = urlsplit(link)
            if parts.scheme or parts.netloc or link.startswith(("mailto:", "javascript:")):
                continue
            target = (path.parent / unquote(parts.path)).resolve() if parts.path else path
            if target.is_dir():
                target = target / "index.html"
            if not target.is_file():
                broken.append(f"{path.relative_to(site)}: {link}")
            elif parts.fragment and target.suffix == ".html" and unquote(parts.fragment) not in pages[target].ids:
                broken.append(f"{path.relative_to(site)}: {link} (no such anchor)")
    return broken


def test_the_site_has_no_broken_internal_link(site):
    assert len(list(site.rglob("*.html"))) > 40
    assert broken_links(site) == []


def test_the_link_checker_finds_a_broken_file_and_a_broken_anchor(tmp_path):
    (tmp_path / "a.html").write_text('<p id="here"><a href="a.html#here">ok</a><a href="#gone">x</a>'
                                     '<img src="img/missing.png"><a href="https://example.org/x">out</a></p>')
    assert broken_links(tmp_path) == ["a.html: #gone (no such anchor)", "a.html: img/missing.png"]


def test_every_public_name_has_an_api_page(site):
    from sphinx.util.inventory import InventoryFile

    with open(site / "objects.inv", "rb") as f:
        inventory = InventoryFile.load(f, "", lambda *parts: "/".join(p.strip("/") for p in parts if p))
    documented = {}
    for kind, entries in inventory.items():
        if kind.startswith("py:"):
            for name, item in entries.items():
                documented[name] = getattr(item, "uri", None) or item[2]
    for name in ftqp.__all__:
        uri = documented.get(f"ftqp.{name}")
        assert uri is not None, f"ftqp.{name} has no entry in the API reference"
        page = site / uri.split("#")[0]
        assert page.is_file(), (name, uri)
        if name not in ("__version__",):  # each class, function, constant and module: a page of its own
            assert page.stem == f"ftqp.{name}" or page.stem == name, (name, uri)
            text = re.sub(r"<[^>]+>", " ", page.read_text(encoding="utf-8"))
            obj = getattr(ftqp, name)
            doc = inspect.getdoc(obj) if inspect.isroutine(obj) or inspect.isclass(obj) or inspect.ismodule(obj) \
                else "Why the jump is zero"  # the one constant: its docstring is in ftqp/closed_form.py
            words = re.findall(r"[A-Za-z]{3,}", re.sub(r":\w+:", "", doc.splitlines()[0]))[:4]
            assert words and all(word in text for word in words), (name, words)  # the page shows its docstring


def test_math_renders_offline(site):
    # MathJax is copied into the site: no page loads a script from the network.
    assert (site / "_static" / "mathjax" / "tex-chtml.js").is_file()
    for path in site.rglob("*.html"):
        assert not [s for s in _parse(path).scripts if urlsplit(s).scheme], path
    math_page = (site / "math.html").read_text(encoding="utf-8")
    assert 'class="math' in math_page and "mathjax/tex-chtml.js" in math_page
    closed_form = (site / "api" / "generated" / "ftqp.closed_form.html").read_text(encoding="utf-8")
    assert "Eq. 56" in closed_form and 'class="math' in closed_form


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.stem)
def test_every_example_runs_and_shows_a_figure(site, example):
    page = site / "auto_examples" / f"{example.stem}.html"
    images = [link for link in _parse(page).links if re.search(rf"sphx_glr_{example.stem}_\d+\.png$", link)]
    assert images, f"{page.name} embeds no figure"
    for image in images:
        assert (page.parent / image).stat().st_size > 5000


def test_a_reference_to_a_name_that_exists_nowhere_stays_broken():
    spec = importlib.util.spec_from_file_location("docs_conf", ROOT / "docs" / "conf.py")
    conf = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(conf)
    assert conf._python_object("ftqp.qp.kkt") is not None
    assert conf._python_object("ftqp.Limits.after_min") is ftqp.Limits  # set in __init__: its class documents it
    assert conf._python_object("ftqp.MappingResult.zero_jump") is ftqp.MappingResult  # a dataclass field
    assert conf._python_object("ftqp.no_such_name") is None
    assert conf._python_object("ftqp.Limits.no_such_attribute") is None


def test_the_landing_page_example_prints_what_it_says():
    text = (ROOT / "docs" / "index.md").read_text()
    (code,) = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "docs/index.md", "exec"), {})
    expected = [line.split("# ")[1].split(" rad/s")[0].split(" m/s")[0].strip()
                for line in code.splitlines() if line.startswith("print(")]
    assert [line.split() for line in out.getvalue().splitlines()] == [want.split() for want in expected]


def test_no_table_cell_is_split_by_a_pipe_in_code_or_math():
    # GitHub and myst both split a table row at every "|", even inside `code` or $math$:
    # a norm written |x| there breaks the row (use \lvert x \rvert in math).
    pages = [ROOT / "README.md", *(ROOT / "docs").glob("*.md"), *(ROOT / "benchmarks" / "results").rglob("*.md")]
    split = [f"{page.relative_to(ROOT)}:{number}: {span}"
             for page in pages for number, line in enumerate(page.read_text().splitlines(), 1) if line.startswith("|")
             for span in re.findall(r"`[^`]*`|\$[^$]*\$", line) if "|" in span]
    assert split == []
