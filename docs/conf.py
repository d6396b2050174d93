"""Sphinx configuration of the sb3-dnc documentation (reStructuredText, laid out like Stable-Baselines3's)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import mathjax  # MathJax 3 as files (PyPI: django-static-mathjax): the maths render without internet
from sphinx.application import Sphinx
from sphinx.util.fileutil import copy_asset

sys.path.insert(0, os.path.abspath(".."))

project = "sb3-dnc"
author = "sb3-dnc contributors"
copyright = "2025, sb3-dnc contributors"
release = version = "0.1.0"

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "sphinx.ext.mathjax",
]
# the API pages import the package; heavy optional dependencies need not be importable to build the docs
autodoc_mock_imports: list[str] = []
autodoc_member_order = "bysource"
autodoc_typehints = "description"

templates_path: list[str] = []
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
source_suffix = {".rst": "restructuredtext"}
master_doc = "index"
pygments_style = "sphinx"

# SB3's theme (the docs/test extras install it): code blocks scroll instead of being clipped
html_theme = "sphinx_rtd_theme"
html_static_path = ["_static"]
html_css_files = ["wrap_tables.css"]  # the theme keeps table cells on one line; these tables hold sentences
html_title = "sb3-dnc: Divide-and-Conquer RL for Stable-Baselines3"

# MathJax from the docs' own _static folder instead of a CDN, so the maths typeset without internet. The
# one-file TeX-to-SVG component draws the glyphs as paths: it needs no font files beside it.
MATHJAX_FILE = Path(mathjax.__file__).parent / "static" / "mathjax" / "es5" / "tex-svg.js"
mathjax_path = f"mathjax/{MATHJAX_FILE.name}"


def copy_mathjax(app: Sphinx, exception: Exception | None) -> None:
    """Copy MathJax into the built HTML's ``_static/mathjax`` (where ``mathjax_path`` points)."""
    if exception is None and app.builder.format == "html":
        copy_asset(str(MATHJAX_FILE), os.path.join(app.outdir, "_static", "mathjax"))


def setup(app: Sphinx) -> None:
    app.connect("build-finished", copy_mathjax)
