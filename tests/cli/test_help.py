"""Every command explains itself: positional arguments have help, and synthesize says when it exits 2."""

from __future__ import annotations

import argparse

from choreo.cli import build_parser, main


def _commands(parser: argparse.ArgumentParser, path: tuple[str, ...] = ("choreo",)):
    """(command path, its parser) for the parser and every subcommand below it."""
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _commands(sub, (*path, name))


def test_every_positional_argument_has_help():
    missing = [
        f"{' '.join(path)} {action.dest}"
        for path, parser in _commands(build_parser())
        for action in parser._actions
        if not action.option_strings
        and not isinstance(action, argparse._SubParsersAction)
        and not (action.help or "").strip()
    ]
    assert missing == []


def test_the_walk_reaches_nested_commands():
    paths = {" ".join(path) for path, _ in _commands(build_parser())}
    assert {"choreo grid", "choreo mocap clip add", "choreo dance-type list", "choreo synthesize"} <= paths


def test_synthesize_help_says_what_exits_2(capsys):
    assert main(["synthesize", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())  # as one line, whatever the terminal's width
    assert "Exit 2, with a message naming the cause and before anything is written, when there is nothing" in text
    assert "Exit 2 also when --video cannot be encoded" in text
