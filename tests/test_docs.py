"""The documentation check (docs/check_html.py) on small Sphinx projects built here."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imsave
from sphinx.cmd.build import build_main

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("check_html", ROOT / "docs" / "check_html.py")
check_html = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(check_html)

# The defect of the first docs/training.rst: a table directive glued to a title underline renders as text,
# and sphinx-build -W passes.
GLUED_DIRECTIVE = """Broken
======

Methods
~~~~~~~

=====================.. list-table::
   :header-rows: 1

   * - alpha
     - return
   * - 0
     - -668
"""
# Markup shown on purpose (literal text) and a table and an image that render.
CLEAN = """Clean
=====

Write ``.. list-table::`` and a title underline such as ``=====`` in reST:

.. code-block:: rst

   Title
   =====

   .. list-table::
      :header-rows: 1

.. list-table::
   :header-rows: 1

   * - alpha
     - return
   * - 0.1
     - -238

.. image:: images/used.png
"""


def _project(folder: Path, pages: dict[str, str], images: list[str]) -> Path:
    """A Sphinx project with the given pages (all in the index's toctree) and images of distinct content."""
    folder.mkdir()
    (folder / "conf.py").write_text('project = "check"\nexclude_patterns = ["_build"]\n')
    toctree = "\n".join(f"   {name}" for name in pages)
    (folder / "index.rst").write_text(f"Index\n=====\n\n.. toctree::\n\n{toctree}\n")
    for name, text in pages.items():
        (folder / f"{name}.rst").write_text(text)
    for i, image in enumerate(images):
        (folder / image).parent.mkdir(parents=True, exist_ok=True)
        imsave(folder / image, np.full((4, 4), float(i)), vmin=0, vmax=len(images))
    return folder


def _build(folder: Path) -> Path:
    """Build the project into its own ``_build`` folder (as docs/_build lies inside docs/), warnings as errors."""
    html = folder / "_build"
    assert build_main(["-W", "-q", "-b", "html", str(folder), str(html)]) == 0
    return html


@pytest.fixture(scope="module")
def defective(tmp_path_factory) -> tuple[Path, Path]:
    images = ["images/used.png", "images/figures/unused.png"]
    source = _project(tmp_path_factory.mktemp("docs") / "defective", {"broken": GLUED_DIRECTIVE, "clean": CLEAN},
                      images)
    return source, _build(source)


def test_markup_shown_as_text_is_found_on_its_page_only(defective):
    _, html = defective
    problems = check_html.markup_shown_as_text(str(html))
    assert problems and all(problem.startswith("broken.html: reST markup shown as text") for problem in problems)
    assert any(".. list-table::" in problem for problem in problems)
    assert any("=====================" in problem for problem in problems)


def test_an_image_that_no_page_shows_is_found(defective):
    source, html = defective
    # used.png is shown by clean.html; Sphinx's copies in _build/_images are not sources
    assert check_html.unused_images(str(source), str(html)) == [
        f"{source / 'images/figures/unused.png'}: image used by no page (show it with `.. image::` or delete it)"]


def test_main_fails_on_defects_and_passes_a_clean_build(defective, tmp_path, capsys):
    source, html = defective
    assert check_html.main([str(source), str(html)]) == 1
    # the glued line twice (as an underline and as a directive), and the unused image
    assert f"docs check: 3 problem(s) in {html}" in capsys.readouterr().out
    clean = _project(tmp_path / "clean", {"clean": CLEAN}, ["images/used.png"])
    assert check_html.main([str(clean), str(_build(clean))]) == 0
    with pytest.raises(SystemExit) as exit_info:
        check_html.main([str(clean), str(tmp_path / "not_built")])
    assert exit_info.value.code == 2
