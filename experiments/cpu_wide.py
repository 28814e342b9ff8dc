"""The cpu_wide protocol: the cpu protocol's dataset and schedule at channel width 0.5
(experiments/map_prediction.py says why); its tables go to experiments/results/cpu_wide/.

    rsmp train --config experiments/cpu_wide.py:m5 --run-dir runs/cpu_wide-m5
    make ablation PROTOCOL=cpu_wide SEEDS=0,1,2 VARIANTS=m0,m5   # then: make tables PROTOCOL=cpu_wide
"""

from map_prediction import make_config


def get_config(arg=None):
    return make_config("cpu_wide", arg or "m5")
