"""Sphinx configuration of the manipctl documentation (``make docs``).

The API reference page is generated here from ``manipctl.__all__`` (so it names
every public object), and the gallery from ``examples/plot_*.py`` by
sphinx-gallery. ``-D plot_gallery=0`` builds without running the examples (the
test suite runs them itself).
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))

import manipctl  # noqa: E402

project = "manipctl"
author = "the manipctl developers"
release = version = manipctl.__version__
extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "auto_examples/*.ipynb", "auto_examples/*.py", "auto_examples/*.zip"]
html_theme = "furo"
html_title = "manipctl"
myst_heading_anchors = 3
napoleon_numpy_docstring = True
napoleon_google_docstring = False
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # the docstrings give shapes and units
suppress_warnings = ["myst.header"]
sphinx_gallery_conf = {
    "examples_dirs": str(HERE.parent / "examples"),
    "gallery_dirs": str(HERE / "auto_examples"),
    "filename_pattern": r"/plot_",
    "download_all_examples": False,
    "within_subsection_order": "FileNameSortKey",
    "matplotlib_animations": False,
    "remove_config_comments": True,
}


def _api_page() -> str:
    """docs/api.rst: one entry per name in manipctl.__all__, classes with members."""
    import inspect

    lines = [
        "API reference",
        "=============",
        "",
        "Every public name of ``manipctl`` (``manipctl.__all__``), from its docstring.",
        "Shapes are ``(n,)`` for joints, ``(m,)`` for task coordinates, ``(N, ...)`` for",
        "recorded samples; units are SI (rad, m, s, N m).",
        "",
        ".. currentmodule:: manipctl",
        "",
    ]
    for name in manipctl.__all__:
        obj = getattr(manipctl, name)
        if inspect.isclass(obj):
            lines += [f".. autoclass:: {name}", "   :members:", ""]
        elif callable(obj):
            lines += [f".. autofunction:: {name}", ""]
        else:
            lines += [f".. autodata:: {name}", ""]
    import manipctl.identification as ident

    lines += [
        "Identification",
        "--------------",
        "",
        "``manipctl.identification`` (``manipctl.identification.__all__``): excitation design,",
        "recorded data, the estimate and its use as a model (``identify``, ``load_identified``,",
        "``design_excitation`` and ``Recording`` are above, as ``manipctl`` names).",
        "",
        ".. currentmodule:: manipctl.identification",
        "",
    ]
    for name in ident.__all__:
        if name in manipctl.__all__:  # documented above as manipctl.NAME
            continue
        obj = getattr(ident, name)
        if inspect.isclass(obj):
            lines += [f".. autoclass:: {name}", "   :members:", ""]
        elif callable(obj):
            lines += [f".. autofunction:: {name}", ""]
    return "\n".join(lines) + "\n"


(HERE / "api.rst").write_text(_api_page())
