"""The paper's protocol (section 4.2): Adam lr 2e-4, batch 8, 50 epochs, full widths; for a GPU.

    rsmp build-dataset --protocol paper --out data/maps/paper
    rsmp train --config experiments/paper.py:m5 --run-dir runs/paper-m5
    rsmp eval --run-dir runs/paper-m5 --split test

Variants: m0..m5, m5_lambda0.1/0.5/0.7/0.9, sscnav, no_prediction (experiments/map_prediction.py).
"""

from map_prediction import make_config


def get_config(arg=None):
    return make_config("paper", arg or "m5")
