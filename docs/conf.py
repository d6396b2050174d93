"""Sphinx configuration of the sb3-dnc documentation (reStructuredText, laid out like Stable-Baselines3's)."""

from __future__ import annotations

import importlib.util
import os
import sys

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

# SB3's theme when it is installed, Sphinx's built-in one otherwise (the docs build without extra packages)
html_theme = "sphinx_rtd_theme" if importlib.util.find_spec("sphinx_rtd_theme") else "alabaster"
html_static_path: list[str] = []
html_title = "sb3-dnc: Divide-and-Conquer RL for Stable-Baselines3"
