"""The main job of `make demo`: a narrow RSMPNet trained for ~2 minutes on the smoke dataset.

    rsmp build-dataset --protocol smoke --out data/demo/maps
    rsmp train --config experiments/demo.py:m5 --run-dir data/demo/run-m5
    rsmp eval --run-dir data/demo/run-m5 --split test
    rsmp predict --run-dir data/demo/run-m5 data/demo/maps/test/shard-00000.npz

Variants: as experiments/cpu.py. It shows the pipeline working, not the paper's numbers.
"""

from map_prediction import make_config


def get_config(arg=None):
    return make_config("demo", arg or "m5")
