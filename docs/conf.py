"""Sphinx configuration of ftqp's documentation site.

Build: ``python -m sphinx -W --keep-going -b html docs docs/_build/html`` from the root of a
source checkout (the ``docs`` extra). The gallery's examples (``examples/``) run during the
build; tests/test_docs_site.py builds the site the same way and checks its links.
"""

from __future__ import annotations

import importlib
import inspect
import os
import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))  # this checkout's ftqp, even where another one is installed

from sphinx.errors import PycodeError  # noqa: E402
from sphinx.ext import autosummary  # noqa: E402
from sphinx.pycode import ModuleAnalyzer  # noqa: E402
from sphinx.util.logging import get_node_location  # noqa: E402
from sphinx.util.nodes import make_refnode  # noqa: E402

import ftqp  # noqa: E402

project = "ftqp"
author = "ftqp developers"
copyright = "ftqp developers"
release = version = ftqp.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
    "sphinx-mathjax-offline",  # MathJax 3 copied into _static: equations render without a network
]

exclude_patterns = ["_build", "runs", "auto_examples/*.ipynb", "auto_examples/*.py", "**.zip", "**.md5"]
templates_path = ["_templates"]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"

nitpicky = True
nitpick_ignore_regex = [
    # Third-party types in signatures and numpydoc type fields: no intersphinx (builds offline).
    ("py:class", r"(numpy|np|scipy|qpsolvers|casadi|dask|distributed|zarr|pandas|pinocchio|matplotlib)\b.*"),
    # The standard library's, likewise.
    ("py:class", r"(collections|pathlib|enum|abc|typing|os|concurrent|threading)\..*"),
    # Sphinx splits a string annotation "dict[str, ...]" at its comma and looks up "dict[str".
    ("py:class", r"dict\[str"),
]

# numpydoc renders the docstrings (all in its format); type hints go in the signatures.
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
autodoc_typehints = "signature"
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": True}
autosummary_generate = True
# The paper's "(Eq. 56)" and "Sec. 5.3" end no sentence of the API tables' one-line summaries.
autosummary.WELL_KNOWN_ABBREVIATIONS = (*autosummary.WELL_KNOWN_ABBREVIATIONS, "Eq.", "Eqs.", "Sec.")
autosummary_imported_members = True

myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

html_theme = "furo"
html_title = f"ftqp {release}"
html_static_path = ["_static"]
html_css_files = ["math.css"]

sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "download_all_examples": False,
    "remove_config_comments": True,
    "matplotlib_animations": False,
    "within_subsection_order": "FileNameSortKey",
    "show_memory": False,
    "write_computation_times": False,  # its page loads jQuery from a CDN
    "image_scrapers": ("matplotlib",),
    "reset_modules": ("matplotlib",),
}
os.environ.setdefault("MPLBACKEND", "agg")


def _remove_stale_outputs() -> None:
    """Forget generated pages whose source is gone (a renamed example or API name), which -W would fail on."""
    shutil.rmtree(HERE / "api" / "generated", ignore_errors=True)  # autosummary rewrites it every build
    gallery = HERE / "auto_examples"
    examples = {path.stem for path in (ROOT / "examples").glob("*.py")}
    if any(page.stem not in examples for page in gallery.glob("plot_*.rst")):
        shutil.rmtree(gallery)


_remove_stale_outputs()


def _sets_attribute(cls, attr: str) -> bool:
    """Whether the methods of class ``cls`` assign ``self.attr``."""
    try:
        return isinstance(cls, type) and f"self.{attr}" in inspect.getsource(cls)
    except (OSError, TypeError):
        return False


def _python_object(path: str):
    """The object that a dotted ``ftqp`` path names, or None: ``ftqp.qp.kkt``, ``ftqp.Limits.bounds``."""
    parts = path.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for i, attr in enumerate(parts[cut:]):
            fields = getattr(obj, "__dataclass_fields__", None) or getattr(obj, "__annotations__", {})
            if hasattr(obj, attr):
                obj = getattr(obj, attr)
            elif i == len(parts[cut:]) - 1 and (attr in fields or _sets_attribute(obj, attr)):
                return obj  # an instance attribute: its class documents it
            else:
                return None
        return obj
    return None


def _resolve_python_reference(app, env, node, contnode):
    """Resolve a ``py`` reference that Sphinx's exact lookup missed, or leave it broken.

    Docstrings name their module's neighbours as Python code does (``:data:`PRIORITY```,
    ``:attr:`QPResult.status```, ``:mod:`kkt```). Such a name links to the documented
    ``ftqp`` object it ends, the public path first; an attribute listed in a numpydoc
    "Attributes" section links to its class. A name that exists in the code but has no
    page (a helper, a private module) is shown as code without a link. Only a name that
    exists nowhere stays unresolved, and ``nitpicky`` with ``-W`` fails the build on it.
    """
    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"].lstrip("~.")
    module, cls = node.get("py:module") or "", node.get("py:class") or ""
    domain = env.get_domain("py")
    objtypes = set(domain.objtypes_for_role(node["reftype"]) or ())
    if node["reftype"] in ("attr", "meth"):
        objtypes.add("class")  # an attribute without an entry of its own: its class's page
    owners = [target, target.rpartition(".")[0]] if node["reftype"] in ("attr", "meth") else [target]
    for name in owners:
        matches = [full for full, obj in domain.objects.items() if name and obj.objtype in objtypes
                   and (full == name or full.endswith("." + name))]
        if matches:
            full = min(matches, key=lambda m: (m.count("."), m))  # the public path, ftqp.X
            entry = domain.objects[full]
            return make_refnode(app.builder, node["refdoc"], entry.docname, entry.node_id, contnode, full)
    source = Path((get_node_location(node) or "").partition(":")[0])
    where = ".".join(source.relative_to(ROOT).with_suffix("").parts) if source.is_relative_to(ROOT) else ""
    where = where.removesuffix(".__init__")
    scopes = [f"{module}.{cls}", module, module.rpartition(".")[0], where, where.rpartition(".")[0], "ftqp", ""]
    if any(_python_object(f"{scope}.{target}".lstrip(".")) is not None for scope in scopes if scope or target):
        return contnode
    return None


def _docstring_of_reexported_data(app, what, name, obj, options, lines):
    """Give a constant that a package re-exports (``ftqp.ZERO_JUMP_CONDITIONS``) its docstring from where it is defined.

    Sphinx reads the docstring of a module-level constant from the source of the module that
    documents it, and ``ftqp/__init__.py`` only imports it; without it, the page would show the
    docstring of ``dict``.
    """
    own = [line for line in lines if line.strip()]
    of_its_type = [line.strip() for line in (type(obj).__doc__ or "").splitlines() if line.strip()]
    if what not in ("data", "attribute") or (own and [line.strip() for line in own] != of_its_type):
        return  # a docstring of its own (not the one of dict or tuple that autodoc falls back on)
    short = name.rpartition(".")[2]
    for modname, module in sorted(sys.modules.items()):
        if modname.startswith("ftqp.") and getattr(module, short, None) is obj and modname != name.rpartition(".")[0]:
            try:
                docs = ModuleAnalyzer.for_module(modname).find_attr_docs()
            except PycodeError:
                continue
            if ("", short) in docs:
                lines[:] = list(docs[("", short)])
                return


# Links that point out of docs/ on GitHub, rewritten to the site's page for the same file.
LINKS = {
    "](../benchmarks/results/REPORT.md)": "](benchmarks.md)",
    "](qpbenchmark/quick/qpbenchmark_set.md)": "](qpbenchmark_set.md)",
    "](results.csv.gz)": "](../benchmarks/results/results.csv.gz)",
}


def _rewrite_links(text: str) -> str:
    for old, new in LINKS.items():
        text = text.replace(old, new)
    return text


def _rewrite_source(app, docname, source):
    source[0] = _rewrite_links(source[0])


def _rewrite_include(app, relative_path, parent_docname, content):
    content[0] = _rewrite_links(content[0])


def setup(app):
    app.connect("autodoc-process-docstring", _docstring_of_reexported_data, priority=400)  # before numpydoc
    app.connect("source-read", _rewrite_source)
    app.connect("include-read", _rewrite_include)
    app.connect("missing-reference", _resolve_python_reference)
