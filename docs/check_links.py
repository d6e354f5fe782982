#!/usr/bin/env python3
"""Check every relative link of the built book, and of some Markdown files.

    mdbook build docs
    python3 docs/check_links.py docs/book [--markdown README.md ...]

For every HTML file under the book directory, each relative `href` and `src`
must name a file that exists (a page of the book, or a file of the
repository beside it), and each `#anchor` must be an `id` (or `name`) in the
page it points to. External links (`https:`, `mailto:`, ...) are not
fetched. Each `--markdown FILE` is checked the same way at the Markdown
level: its relative links must name existing files, and an anchor into a
Markdown file must be one of that file's headings (GitHub's rule for
turning a heading into an anchor). Prints one line per broken link and exits
1 when there is any, 0 otherwise. Standard library only.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from html.parser import HTMLParser
from urllib.parse import unquote, urlsplit

LINK_ATTRIBUTES = {"href", "src"}


class Page(HTMLParser):
    """The links, ids and `<base href>` of one HTML page."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.links: list[tuple[int, str]] = []
        self.ids: set[str] = set()
        self.base: str | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for name, value in attrs:
            if value is None:
                continue
            if name in ("id", "name") and (name == "id" or tag == "a"):
                self.ids.add(value)
            elif tag == "base" and name == "href":
                self.base = value
            elif name in LINK_ATTRIBUTES and tag != "base":
                self.links.append((self.getpos()[0], value))


def parse_html(path: str) -> Page:
    page = Page()
    with open(path, encoding="utf-8") as f:
        page.feed(f.read())
    return page


def is_external(link: str) -> bool:
    parts = urlsplit(link)
    return bool(parts.scheme) or link.startswith("//")


def resolve(link_path: str, page_dir: str, base: str | None, book: str) -> str:
    """The file a relative link's path names, as mdBook's pages resolve it."""
    path = unquote(link_path)
    if base is not None:
        # mdBook's 404 page sets <base href="/">: its links start at the book's root.
        root = (
            os.path.join(book, base.lstrip("/"))
            if base.startswith("/")
            else os.path.join(page_dir, base)
        )
        return os.path.normpath(os.path.join(root, path))
    if path.startswith("/"):
        return os.path.normpath(os.path.join(book, path.lstrip("/")))
    return os.path.normpath(os.path.join(page_dir, path))


def check_book(book: str) -> list[str]:
    pages: dict[str, Page] = {}
    for directory, _, files in os.walk(book):
        for name in files:
            if name.endswith(".html"):
                path = os.path.normpath(os.path.join(directory, name))
                pages[path] = parse_html(path)
    if not pages:
        return [f"{book}: no HTML files (run `mdbook build docs` first)"]
    broken = []
    for path, page in sorted(pages.items()):
        page_dir = os.path.dirname(path)
        for line, link in page.links:
            if is_external(link) or link.startswith(("javascript:", "data:")):
                continue
            parts = urlsplit(link)
            if parts.path:
                target = resolve(parts.path, page_dir, page.base, book)
                if os.path.isdir(target):
                    target = os.path.join(target, "index.html")
            else:
                target = path
            where = f"{os.path.relpath(path)}:{line}: {link}"
            if not os.path.exists(target):
                broken.append(f"{where}: no file {os.path.relpath(target)}")
                continue
            fragment = unquote(parts.fragment)
            if fragment and target in pages and fragment not in pages[target].ids:
                broken.append(f"{where}: no anchor #{fragment} in {os.path.relpath(target)}")
    return broken


# Markdown: [text](target) and [text]: target, outside code.
INLINE_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
REFERENCE_LINK = re.compile(r"^\s*\[[^\]]+\]:\s*(\S+)", re.MULTILINE)
FENCE = re.compile(r"^(```|~~~).*?^\1", re.MULTILINE | re.DOTALL)
CODE_SPAN = re.compile(r"`[^`\n]*`")


def github_anchor(heading: str) -> str:
    """The anchor GitHub gives a Markdown heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def markdown_anchors(path: str) -> set[str]:
    with open(path, encoding="utf-8") as f:
        text = FENCE.sub("", f.read())
    anchors: set[str] = set()
    for match in re.finditer(r"^#{1,6}\s+(.*?)\s*#*\s*$", text, re.MULTILINE):
        anchor = github_anchor(match.group(1))
        candidate, n = anchor, 0
        while candidate in anchors:
            n += 1
            candidate = f"{anchor}-{n}"
        anchors.add(candidate)
    return anchors


def check_markdown(path: str) -> list[str]:
    with open(path, encoding="utf-8") as f:
        text = CODE_SPAN.sub("", FENCE.sub("", f.read()))
    broken = []
    for match in list(INLINE_LINK.finditer(text)) + list(REFERENCE_LINK.finditer(text)):
        link = match.group(1)
        if is_external(link):
            continue
        parts = urlsplit(link)
        target = (
            os.path.normpath(os.path.join(os.path.dirname(path), unquote(parts.path)))
            if parts.path
            else path
        )
        where = f"{path}: {link}"
        if not os.path.exists(target):
            broken.append(f"{where}: no file {os.path.relpath(target)}")
        elif parts.fragment and target.endswith(".md"):
            if unquote(parts.fragment) not in markdown_anchors(target):
                broken.append(f"{where}: no heading #{parts.fragment} in {os.path.relpath(target)}")
    return broken


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("book", help="the built book, e.g. docs/book")
    parser.add_argument(
        "--markdown", nargs="*", default=[], metavar="FILE", help="Markdown files to check as well"
    )
    args = parser.parse_args()
    if not os.path.isdir(args.book):
        print(f"check_links.py: {args.book} is not a directory (run `mdbook build docs` first)")
        return 1
    broken = check_book(os.path.normpath(args.book))
    for path in args.markdown:
        broken += check_markdown(path)
    for line in broken:
        print(line)
    if broken:
        print(f"check_links.py: {len(broken)} broken links")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
