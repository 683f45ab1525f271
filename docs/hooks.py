"""MkDocs hook: the command-line reference is generated from otil's own argparse parser, so it never drifts."""

from __future__ import annotations

import argparse
import os
import sys

MARKER = "<!-- otil-cli-reference -->"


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


def on_page_markdown(markdown: str, **_kwargs: object) -> str:
    return markdown.replace(MARKER, _reference()) if MARKER in markdown else markdown
