"""rsmp: semantic map prediction (RSMPNet) and visual semantic navigation, from simulation to tables.

The stages, in the order data flows through them (each command's --help says more):

  simulate, preview            houses, an RGB-D-semantic camera and episodes as MCAP recordings
  build-dataset, accumulate    accumulated partial semantic maps + ground truth (or your own recording's maps)
  train                        a map predictor: RSMPNet M0-M5 or a baseline, chosen by a config
  eval, predict, ship          scores on a split (mIoU, mF1, mAcc); predictions for maps or a recording (by
                               default with the shipped model); installing a run as the shipped model
  knockout                     a trained model scored with its relationship modules switched off
  relation-audit               the floor of the relationship loss L_A on a dataset, beside the runs' final L_A
  control                      the relational control benchmark: its rule checked, its references, its table
  ablation, tables, summary    every run of the paper's Tables 1-3, the tables, every protocol's rows side by side
  figures                      the paper's Figs. 8-9 from trained run directories
  budget                       M5 - M0 at 1x, 2x and 4x the cpu protocol's steps (issue 31)
  nav                          the navigation system: collect images, train heads, run closed loop
  objectnav                    object-goal navigation in the houses with predicted maps (episodes, run, report)

Bad input is reported in one line, exit code 2; a full disk (or file-size limit) in one line, exit code 1.
Docs: docs/*.md of the repository.
"""

import argparse
import importlib
import sys

from rsmp_jax.errors import UserError
from rsmp_jax.files import write_error

# One module a stage, each exposing `register(subparsers)`: it adds its parsers with
# `parser.set_defaults(run=fn)`, and `fn(args)` returns an exit code (or None for 0). Heavy imports
# (jax) happen inside `fn`, so `rsmp --help` is quick.
COMMAND_MODULES = (
    "rsmp_jax.sim.commands",
    "rsmp_jax.data.commands",
    "rsmp_jax.train.commands",
    "rsmp_jax.eval.commands",
    "rsmp_jax.campaign.commands",
    "rsmp_jax.nav.commands",
    "rsmp_jax.objectnav.commands",
)


def build_parser() -> argparse.ArgumentParser:
    summary, _, stages = __doc__.partition("\n\n")
    parser = argparse.ArgumentParser(prog="rsmp", description=summary + "\n\n" + stages,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        code = args.run(args)
    except KeyboardInterrupt:
        print("rsmp: interrupted", file=sys.stderr)
        return 130
    except OSError as err:  # a write outside rsmp_jax.files (a library's own file); every write there is one line
        if err.filename is None or write_error(err, err.filename) is err:
            raise
        print(f"rsmp: error: {write_error(err, err.filename)}", file=sys.stderr)
        return write_error(err, err.filename).exit_code
    except UserError as err:
        print(f"rsmp: {err.label}{err}", file=sys.stderr)
        return err.exit_code
    return 0 if code is None else int(code)


if __name__ == "__main__":
    sys.exit(main())
