"""A seconds-long version of every variant, for tests and for trying the commands.

    rsmp build-dataset --protocol smoke --out data/maps/smoke
    rsmp train --config experiments/smoke.py:m5 --run-dir runs/smoke-m5
    rsmp eval --run-dir runs/smoke-m5 --split test

Variants: as experiments/cpu.py.
"""

from map_prediction import make_config


def get_config(arg=None):
    return make_config("smoke", arg or "m5")
