"""The relational control benchmark at 5x the control protocol's steps (7,000; experiments/map_prediction.py,
protocol "control_5x"): the budget at which M0 learns the rule, and whether a relation row learns it sooner.

    make ablation PROTOCOL=control_5x SEEDS=0 VARIANTS=m0,m5_belief_hard,m0_heads,m5    # then: make tables
"""

from map_prediction import make_config


def get_config(arg=None):
    return make_config("control_5x", arg or "m0")
