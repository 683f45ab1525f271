"""MkDocs hooks: the command-line reference is generated from otil's own argparse parser, so it never drifts,
and the changelog page is the repository's CHANGELOG.md."""

from __future__ import annotations

import argparse
import os
import sys

MARKER = "<!-- otil-cli-reference -->"
CHANGELOG = "<!-- otil-changelog -->"


def _reference() -> str:
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "src"))
    from otil.cli import build_parser

    parser = build_parser()
    os.environ["COLUMNS"] = "100"
    out = [f"```text\n{parser.format_help()}```\n"]
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        out.append(f"## otil {name}\n\n```text\n{p.format_help()}```\n")
    return "\n".join(out)


def _changelog() -> str:
    with open(os.path.join(os.path.dirname(__file__), "..", "CHANGELOG.md")) as f:
        text = f.read()
    return text.split("\n", 1)[1]  # below its own title: the page has one


def on_page_markdown(markdown: str, **_kwargs: object) -> str:
    if CHANGELOG in markdown:
        markdown = markdown.replace(CHANGELOG, _changelog())
    return markdown.replace(MARKER, _reference()) if MARKER in markdown else markdown
