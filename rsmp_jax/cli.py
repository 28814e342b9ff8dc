"""The `rsmp` command line: one sub-command module per stage, each exposing `register(subparsers)`.

A sub-command module adds its parsers with `parser.set_defaults(run=fn)`; `fn(args)` returns an exit
code (or None for 0). Heavy imports (jax) happen inside `fn`, so `rsmp --help` is quick.
Bad input raises `rsmp_jax.errors.UserError`, printed here as one line with exit code 2.
"""

import argparse
import importlib
import sys

from rsmp_jax.errors import UserError

COMMAND_MODULES = (
    "rsmp_jax.sim.commands",
    "rsmp_jax.train.commands",
    "rsmp_jax.mapping.commands",
    "rsmp_jax.nav.commands",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rsmp", description=__doc__.splitlines()[0])
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        code = args.run(args)
    except UserError as err:
        print(f"rsmp: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rsmp: interrupted", file=sys.stderr)
        return 130
    return 0 if code is None else int(code)


if __name__ == "__main__":
    sys.exit(main())
