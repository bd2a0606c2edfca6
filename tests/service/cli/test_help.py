"""Every option, positional argument, command and action of the ``fpca`` command line explains itself: the test
walks argparse's parsers (subcommands and their own choices such as ``kernels {list,show,pull}``), so an option
added without ``help=`` fails here."""

from __future__ import annotations

import argparse
from collections.abc import Iterator

from service.cli import build_parser


def _parsers(parser: argparse.ArgumentParser, path: str) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _parsers(sub, f"{path} {name}")


def _undocumented(parser: argparse.ArgumentParser, path: str) -> list[str]:
    missing = []
    for action in parser._actions:
        name = "/".join(action.option_strings) or action.dest
        if isinstance(action, argparse._SubParsersAction):
            helped = {choice.dest for choice in action._choices_actions if choice.help}
            missing += [f"{path} {command} (command)" for command in action.choices if command not in helped]
        elif not (action.help or "").strip() or action.help == argparse.SUPPRESS:
            missing.append(f"{path} {name}")
        elif action.choices is not None and not action.option_strings and isinstance(action.choices, list):
            # an action word (`fpca data where|verify|fetch`): each choice is explained in the help text
            text = action.help or ""
            missing += [f"{path} {name}={choice}" for choice in action.choices if f"{choice}" not in text]
    return missing


def test_every_option_and_action_has_help() -> None:
    missing = [m for path, parser in _parsers(build_parser(), "fpca") for m in _undocumented(parser, path)]
    assert not missing, "no help text: " + ", ".join(missing)


def test_the_help_names_serve_as_the_main_job() -> None:
    text = build_parser().format_help()
    serve_line = next(line for line in text.splitlines() if line.strip().startswith("serve "))
    demo_line = next(line for line in text.splitlines() if line.strip().startswith("demo "))
    assert "main job" in serve_line and "main job" not in demo_line


def test_the_walk_sees_subcommand_actions() -> None:
    """The walk reaches the subcommands' own options (a walk that saw only the top level could not fail)."""
    paths = dict(_parsers(build_parser(), "fpca"))
    assert {"fpca kernels", "fpca data", "fpca store", "fpca serve"} <= set(paths)
    kernels = paths["fpca kernels"]
    action = next(a for a in kernels._actions if a.dest == "action")
    assert action.choices == ["list", "show", "pull"]
    bare = argparse.ArgumentParser(prog="x")
    bare.add_argument("--n", type=int)
    bare.add_argument("verb", choices=["a", "b"], help="a: the first")
    assert _undocumented(bare, "x") == ["x --n", "x verb=b"]
