"""Every command the docs give exists as written: parsed by the CLI's own parser, never run.

Commands are read from README.md and docs/*.md: each line of a fenced block, and each inline code
span, that starts with `rsmp`, `make`, `bash` or `python` (after assignments such as `OUT=DIR`). A block
line is a full command, so it must parse (`rsmp_jax.cli.build_parser().parse_args`: subcommand,
required arguments, flag values); an inline span is often a mention (`rsmp train --max-seconds`), so
only its subcommands and flags must exist. `make` targets and the variables set on their command
line must be the Makefile's; every `experiments/FILE.py:VARIANT` a command names must load; every
script a command runs must exist. No jax is imported: the commands import it only when they run.
"""

import argparse
import contextlib
import functools
import io
import re
import shlex
from pathlib import Path

import pytest

from rsmp_jax.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted([ROOT / "README.md", *(ROOT / "docs").glob("*.md")])
ASSIGNMENT = re.compile(r"^[A-Za-z_][A-Za-z_0-9]*=")
PROGRAMS = ("rsmp", "make", "bash", "python", "python3", ".venv/bin/python")  # the commands looked at


def doc_commands(text: str):
    """-> [(line number, command, in a fenced block?)]; a block line's trailing `\\` joins the next,
    a ` # comment` is dropped, and `a && b`, `a; b`, `a | b` are separate commands."""
    found, block, pending = [], False, None
    for number, line in enumerate(text.splitlines(), 1):
        if line.lstrip().startswith("```"):
            block, pending = not block, None
            continue
        if block:
            pending = (pending[0], pending[1] + " " + line.strip()) if pending else (number, line.strip())
            if pending[1].endswith("\\"):
                pending = (pending[0], pending[1][:-1])
                continue
            candidates, pending = [pending], None
        else:
            candidates = [(number, span) for span in re.findall(r"`([^`]+)`", line)]
        for at, candidate in candidates:
            for command in re.split(r"\s*(?:&&|;|\|)\s*", re.sub(r"\s+#.*$", "", candidate)):
                tokens = shlex.split(command)
                while tokens and ASSIGNMENT.match(tokens[0]):
                    tokens = tokens[1:]
                if tokens and tokens[0] in PROGRAMS:
                    found.append((at, tokens, block))
    return found


COMMANDS = [(f"{path.relative_to(ROOT)}:{at}", tokens, block)
            for path in DOCS for at, tokens, block in doc_commands(path.read_text())]


cli_parser = functools.cache(build_parser)  # argparse parsers are reusable: build the one CLI once


def _subparsers(parser):
    return next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)


def resolve(argv):
    """-> (the parser of the deepest subcommand named in argv, the arguments after it)."""
    command = cli_parser()
    while argv and (action := _subparsers(command)) is not None and argv[0] in action.choices:
        command, argv = action.choices[argv[0]], argv[1:]
    return command, argv


def test_the_finder_reads_blocks_spans_continuations_and_comments():
    text = ("Run `rsmp train --config C` or `make nav`.\n"
            "```\nOUT=/tmp/x rsmp eval \\\n  --run-dir R  # scores\nls\n```\n")
    assert doc_commands(text) == [(1, ["rsmp", "train", "--config", "C"], False), (1, ["make", "nav"], False),
                                  (3, ["rsmp", "eval", "--run-dir", "R"], True)]


def test_the_docs_give_commands():
    assert sum(block for _, tokens, block in COMMANDS if tokens[0] == "rsmp") >= 40


@pytest.mark.parametrize("where, tokens, block", [c for c in COMMANDS if c[1][0] == "rsmp"],
                         ids=[f"{w} {' '.join(t[:3])}" for w, t, _ in COMMANDS if t[0] == "rsmp"])
def test_every_rsmp_command_of_the_docs_exists_as_written(where, tokens, block):
    argv = [t.strip("[]") for t in tokens[1:] if t not in ("...", "[...]")]  # `[--top 3]`: an optional part
    if block:
        errors = io.StringIO()
        try:
            with contextlib.redirect_stderr(errors):
                cli_parser().parse_args(argv)
        except SystemExit:
            pytest.fail(f"{where}: `{' '.join(tokens)}`: {errors.getvalue().strip().splitlines()[-1]}")
    command, rest = resolve(argv)
    options = {s for action in command._actions for s in action.option_strings}
    unknown = [t for t in rest if t.startswith("--") and t.split("=")[0] not in options]
    assert command.prog != "rsmp" or argv == ["--help"], f"{where}: `{' '.join(tokens)}`: no such command"
    assert not unknown, f"{where}: `{' '.join(tokens)}`: unknown {unknown}"


def test_every_make_command_of_the_docs_names_a_target_and_variables_of_the_makefile():
    makefile = (ROOT / "Makefile").read_text()
    targets = set(re.findall(r"^([a-z][a-z_-]*):", makefile, re.M))
    variables = set(re.findall(r"^([A-Z_]+)\s*\??:?=", makefile, re.M))
    for where, tokens, _ in (c for c in COMMANDS if c[1][0] == "make"):
        for token in tokens[1:]:
            name = token.split("=")[0]
            assert (name in variables) if "=" in token else (name in targets), f"{where}: `{' '.join(tokens)}`: {name}"


def test_every_config_and_script_a_command_of_the_docs_names_exists():
    from rsmp_jax.configs import load_config

    for where, tokens, _ in COMMANDS:
        for token in tokens:
            for spec in re.findall(r"experiments/\w+\.py:[\w.]+", token):
                assert isinstance(load_config(str(ROOT / spec)), dict), f"{where}: {spec}"
            if re.fullmatch(r"(benchmarks|examples|experiments)/[\w/]+\.(py|sh)", token):
                assert (ROOT / token).is_file(), f"{where}: {token}"
