"""MkDocs hook: pages that list what the code defines are filled from the code at build time, so they cannot drift.

``<!-- generated: finding-codes -->`` becomes the validator's catalogue (``choreo validate --list-codes``) and
``<!-- generated: commands -->`` every subcommand of ``choreo`` with its help and usage, read from the CLI's parser.

The docstrings are written for readers of the source, in reStructuredText's habits (``:func:`validate```, a
literal block after ``Layout::``); the API pages show them without the role names and with one colon.
"""

from __future__ import annotations

import argparse
import os
import re

FINDING_CODES = "<!-- generated: finding-codes -->"
COMMANDS = "<!-- generated: commands -->"
# ``:func:`x``` rendered by Markdown: the role's name before the code span; ``~a.b.C`` names C alone
ROLE = re.compile(r":(?:func|class|mod|data|meth|attr|exc|obj):<code>(?:~(?:[\w.]*\.)?)?")
LITERAL_COLONS = re.compile(r"::(</p>)")


def _subcommands(parser: argparse.ArgumentParser, prefix: str = "choreo"):
    for action in parser._actions:  # argparse has no public walk over subparsers
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                yield f"{prefix} {name}", helps.get(name) or "", sub
                yield from _subcommands(sub, f"{prefix} {name}")


def commands_markdown() -> str:
    from choreo.cli import build_parser

    os.environ["COLUMNS"] = "110"  # argparse wraps usage at the terminal's width; a fixed one keeps builds equal
    rows = ["| command | what it does |", "|---|---|"]
    blocks = []
    for name, help_text, sub in _subcommands(build_parser()):
        rows.append(f"| `{name}` | {help_text} |")
        blocks += [f"### `{name}`", "", help_text, "", "```text", sub.format_help().rstrip(), "```", ""]
    return "\n".join(rows) + "\n\n## Usage of each command\n\n" + "\n".join(blocks)


def on_page_markdown(markdown: str, **_kwargs) -> str:
    if FINDING_CODES in markdown:
        from choreo.dataset.validate import codes_table

        markdown = markdown.replace(FINDING_CODES, codes_table())
    if COMMANDS in markdown:
        markdown = markdown.replace(COMMANDS, commands_markdown())
    return markdown


def on_page_content(html: str, **_kwargs) -> str:
    if 'class="doc ' not in html and "doc-heading" not in html:  # only pages with generated API docs
        return html
    return LITERAL_COLONS.sub(r":\1", ROLE.sub("<code>", html))
