"""The cpu protocol: the whole ablation on a 2-core CPU in about an hour (experiments/map_prediction.py).

    rsmp build-dataset --protocol cpu --out data/maps/cpu
    rsmp train --config experiments/cpu.py:m5 --run-dir runs/cpu-m5
    rsmp eval --run-dir runs/cpu-m5 --split test
    make ablation          # every variant of Tables 1-3, then `rsmp tables`

Variants: m0..m5, m5_lambda0.1/0.5/0.7/0.9, sscnav, no_prediction.
"""

from map_prediction import make_config


def get_config(arg=None):
    return make_config("cpu", arg or "m5")
