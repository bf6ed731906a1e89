"""Every command's and subcommand's ``--help`` (and ``-h``): its own text, its own options, files that exist.

The commands are read from :data:`ftqp.cli.COMMANDS` and :data:`ftqp.cli.NESTED`, so a new
command or subcommand is checked without an entry here.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from ftqp import cli

ROOT = Path(__file__).resolve().parents[1]

COMMAND_LINES = [(), *((name,) for name in cli.COMMANDS),
                 *((name, child) for name, children in cli.NESTED.items() for child in children)]


def _parser(words: tuple[str, ...]) -> argparse.ArgumentParser:
    parser, rest = cli.parser_for([*words, "--help"])
    if len(words) == 1:
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        return sub.choices[words[0]]
    assert rest == ["--help"]
    return parser


def _options(parser: argparse.ArgumentParser) -> set[str]:
    return {s for action in parser._actions for s in action.option_strings}


def _listed(text: str) -> set[str]:
    """The options the usage lines and the option list name (the prose may mention other commands' options)."""
    usage = text.split("\n\n", 1)[0]
    rows = [line.split("  ", 2)[1] for line in text.splitlines() if re.match(r"^  -", line)]
    return set(re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", "\n".join([usage, *rows])))


def _help(words, flag, capsys) -> str:
    with pytest.raises(SystemExit) as exit_:
        cli.main([*words, flag])
    assert exit_.value.code == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    return captured.out


@pytest.mark.parametrize("words", COMMAND_LINES, ids=lambda w: " ".join(w) or "ftqp")
@pytest.mark.parametrize("flag", ["--help", "-h"])
def test_help_is_the_commands_own(words, flag, capsys):
    text = _help(words, flag, capsys)
    assert text.startswith(f"usage: {' '.join(('ftqp', *words))} ")
    own = _options(_parser(words))
    named = _listed(text)
    assert named <= own, f"{' '.join(words)} --help names options it does not take: {sorted(named - own)}"
    # Every option it takes is listed (argparse.SUPPRESS hides none of them).
    assert {s for s in own if s.startswith("--")} <= named


@pytest.mark.parametrize("words", COMMAND_LINES[1:], ids=" ".join)
def test_siblings_options_are_not_in_the_help(words, capsys):
    """A subcommand's help lists none of the options that only its siblings take (atlas show and atlas)."""
    siblings = ([(c,) for c in cli.COMMANDS] if len(words) == 1
                else [(words[0],), *((words[0], c) for c in cli.NESTED[words[0]])])
    own = _options(_parser(words))
    text = _help(words, "--help", capsys)
    for sibling in siblings:
        if sibling == words:
            continue
        foreign = {s for s in _options(_parser(sibling)) - own if s.startswith("--")}
        shown = foreign & _listed(text)
        assert not shown, f"{' '.join(words)} --help shows {' '.join(sibling)}'s options {sorted(shown)}"


@pytest.mark.parametrize("words", COMMAND_LINES, ids=lambda w: " ".join(w) or "ftqp")
def test_help_cites_only_files_of_the_repository(words, capsys):
    text = _help(words, "--help", capsys)
    cited = re.findall(r"(?<![\w./-])((?:docs|benchmarks|examples|tests|ftqp)/[\w./-]*[\w/])", text)
    missing = [c for c in cited if not (ROOT / c).exists()]
    assert not missing, f"{' '.join(words)} --help cites {missing}, not in the repository"


def test_atlas_show_is_parsed_by_its_own_parser(capsys):
    """`ftqp atlas show` refuses the compute options instead of ignoring them."""
    with pytest.raises(SystemExit) as exit_:
        cli.main(["atlas", "show", "store.zarr", "--samples", "10"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.splitlines()[-1] == "ftqp atlas show: error: unrecognized arguments: --samples 10"


def test_show_after_options_says_where_it_goes(capsys):
    assert cli.main(["atlas", "--samples", "10", "show", "store.zarr"]) == 1
    assert capsys.readouterr().err == ("ftqp atlas: error: `show` goes right after `atlas`: "
                                       "ftqp atlas show STORE [options]\n")
