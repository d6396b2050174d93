"""Check the built HTML documentation for what ``sphinx-build -W`` lets through.

Usage (after the build, as the README's test command runs it)::

    sphinx-build -W -q -b html docs docs/_build && python docs/check_html.py docs docs/_build

Two defects pass a strict Sphinx build without a warning:

* reST markup shown as text: a directive that the parser did not recognize (glued to a title underline, or
  indented wrongly) is rendered as a paragraph, so ``.. list-table::`` or ``=====`` appear on the page;
* an image under the documentation's folder that no page shows (a figure that was meant to be on a page).

Literal text (code blocks and inline literals) is not checked: markup may be shown there on purpose.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import re
import sys
from collections.abc import Iterator, Sequence
from html.parser import HTMLParser

# ".. list-table::", ".. code-block:: bash", ".. image:: x.png" shown as text
DIRECTIVE = re.compile(r"\.\. [A-Za-z][\w:-]*::")
# a title underline or overline: 4 or more of the same punctuation character that reST uses for titles
UNDERLINE = re.compile(r"([=\-~^\"'`#*+])\1{3,}")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".gif", ".svg", ".webp")
LITERAL_TAGS = {"pre", "code", "script", "style", "textarea"}


class PageParser(HTMLParser):
    """The text of a page outside literal blocks, and the files its images and links point to."""

    def __init__(self) -> None:
        super().__init__()
        self.text: list[str] = []
        self.references: list[str] = []
        self._literal_depth = 0

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag in LITERAL_TAGS:
            self._literal_depth += 1
        attributes = dict(attrs)
        reference = attributes.get("src") if tag == "img" else attributes.get("href") if tag == "a" else None
        if reference:
            self.references.append(reference)

    def handle_endtag(self, tag: str) -> None:
        if tag in LITERAL_TAGS and self._literal_depth:
            self._literal_depth -= 1

    def handle_data(self, data: str) -> None:
        if not self._literal_depth:
            self.text.append(data)


def html_pages(html_dir: str) -> Iterator[str]:
    """Every ``.html`` file of a built documentation, sorted."""
    for root, folders, files in os.walk(html_dir):
        folders.sort()
        for name in sorted(files):
            if name.endswith(".html"):
                yield os.path.join(root, name)


def parse_page(path: str) -> PageParser:
    """The parsed page at ``path``."""
    parser = PageParser()
    with open(path, encoding="utf-8") as handle:
        parser.feed(handle.read())
    parser.close()
    return parser


def markup_shown_as_text(html_dir: str) -> list[str]:
    """
    The places where a built page shows reST markup as ordinary text.

    :param html_dir: the HTML builder's output folder
    :return: one line per page and snippet: the page, then the text around the markup
    """
    problems = []
    for page in html_pages(html_dir):
        text = " ".join(parse_page(page).text)
        for pattern in (DIRECTIVE, UNDERLINE):
            for match in pattern.finditer(text):
                snippet = " ".join(text[max(match.start() - 30, 0):match.end() + 30].split())
                problems.append(f"{os.path.relpath(page, html_dir)}: reST markup shown as text: ...{snippet}...")
    return problems


def _digest(path: str) -> str:
    with open(path, "rb") as handle:
        return hashlib.sha256(handle.read()).hexdigest()


def shown_files(html_dir: str) -> set[str]:
    """The files (as content digests) that the built pages' images and links point to inside ``html_dir``."""
    digests = set()
    for page in html_pages(html_dir):
        for reference in parse_page(page).references:
            path = reference.split("#", 1)[0].split("?", 1)[0]
            if not path.lower().endswith(IMAGE_SUFFIXES) or re.match(r"^[a-z]+:", path):
                continue  # not an image, or an external or data URL
            target = os.path.normpath(os.path.join(os.path.dirname(page), path))
            if os.path.isfile(target):
                digests.add(_digest(target))
    return digests


def unused_images(source_dir: str, html_dir: str) -> list[str]:
    """
    The images under the documentation's sources that no built page shows or links to.

    Sphinx copies every image it uses into the build (renaming some), so an image counts as used when a
    page shows a file with the same content.

    :param source_dir: the Sphinx source folder (``docs``)
    :param html_dir: the HTML builder's output folder (skipped when it lies inside ``source_dir``)
    :return: one line per unused image
    """
    shown = shown_files(html_dir)
    build = os.path.abspath(html_dir)
    problems = []
    for root, folders, files in os.walk(source_dir):
        # pruned in place, so that os.walk does not descend into the build
        folders[:] = sorted(f for f in folders if os.path.abspath(os.path.join(root, f)) != build)
        for name in sorted(files):
            path = os.path.join(root, name)
            if name.lower().endswith(IMAGE_SUFFIXES) and _digest(path) not in shown:
                problems.append(f"{path}: image used by no page (show it with `.. image::` or delete it)")
    return problems


def main(argv: Sequence[str] | None = None) -> int:
    """
    Print every problem of the built documentation.

    :param argv: the arguments (default: ``sys.argv[1:]``)
    :return: 0 if there is none, 1 otherwise
    """
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("source_dir", help="the Sphinx source folder (docs)")
    parser.add_argument("html_dir", help="the HTML output folder of sphinx-build -b html (docs/_build)")
    args = parser.parse_args(argv)
    if not os.path.isfile(os.path.join(args.html_dir, "index.html")):
        parser.error(f"{args.html_dir} holds no index.html: build the HTML documentation there first")
    problems = markup_shown_as_text(args.html_dir) + unused_images(args.source_dir, args.html_dir)
    for problem in problems:
        print(problem)
    print(f"docs check: {len(problems)} problem(s) in {args.html_dir}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
