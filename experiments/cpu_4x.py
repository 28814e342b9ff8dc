"""The cpu protocol at 4x its training steps (experiments/map_prediction.py), for the budget table of issue 31
(M0 and M5; rsmp_jax/eval/budget.py, experiments/results/relation/budget.md).

    make ablation PROTOCOL=cpu_4x SEEDS=0,1,2 VARIANTS=m0,m5    # then: make tables
"""

from map_prediction import make_config


def get_config(arg=None):
    return make_config("cpu_4x", arg or "m5")
