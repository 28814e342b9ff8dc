"""The relational control benchmark (issue 31, docs/control.md): maps in which the class of the hidden
object is decided by a key observed more than 20 cells away (experiments/map_prediction.py, protocol
"control"); its results go to experiments/results/control/.

    rsmp build-dataset --protocol control --out data/maps/control       # about a minute
    rsmp train --config experiments/control.py:m0 --run-dir runs/control-m0-s0
    rsmp eval --run-dir runs/control-m0-s0 --split test                 # + the rule cells' scores
    rsmp control baselines                                               # oracle, local-only, No Prediction
    make ablation PROTOCOL=control SEEDS=0,1,2 VARIANTS=m0,m1,m5

Variants: every variant of experiments/map_prediction.py's VARIANTS (m0, m1, m5, ..., and any added there).
"""

from map_prediction import make_config


def get_config(arg=None):
    return make_config("control", arg or "m0")
