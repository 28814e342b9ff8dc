"""Sizing the cpu protocol's training budget and schedule on the val split (issue 11), never on test.

    rsmp train --config experiments/cpu_budget.py:m0-e6 --run-dir runs/cpu_budget-m0-e6
    rsmp eval --run-dir runs/cpu_budget-m0-e6 --split val

ARG is VARIANT-eEPOCHS[-dDECAY][-lRATE][-wWIDTH][-pDATASET]: the cpu protocol's config of VARIANT
(experiments/map_prediction.py) trained for EPOCHS epochs instead of the protocol's, optionally with
the learning rate multiplied by DECAY after every epoch (train key "lr_decay_per_epoch") and with
learning rate RATE instead of the protocol's, at channel width WIDTH instead of 0.25, and on the dataset data/maps/DATASET (a protocol of
experiments/datasets.py whose val split is cpu's, e.g. cpu_houses) instead of data/maps/cpu, under its own protocol name "cpu_budget" so that its
runs never fill the cpu tables. Its eval split is val.
"""

import re

from map_prediction import make_config

ARG = re.compile(r"(?P<variant>.+?)-e(?P<epochs>[1-9][0-9]*)(-d(?P<decay>0\.[0-9]+|1))?(-l(?P<rate>[0-9.]+e-[0-9]+))?(-w(?P<width>[0-9]*\.[0-9]+))?(-p(?P<dataset>[a-z_0-9]+))?")


def get_config(arg=None):
    match = ARG.fullmatch(arg or "m0-e3")
    if match is None:
        raise ValueError(f"expected VARIANT-eEPOCHS[-dDECAY][-lRATE][-wWIDTH][-pDATASET] (e.g. m0-e6, m0-e6-d0.7, "
                         f"sscnav-e1-l2e-4, m0-e6-w0.5 or m0-e1-pcpu_houses), "
                         f"got {arg!r}")
    config = make_config("cpu", match["variant"])
    config.update(name=f"cpu_budget.py:{arg}", protocol="cpu_budget")
    config["train"]["epochs"] = int(match["epochs"])
    if match["decay"] is not None:
        config["train"]["lr_decay_per_epoch"] = float(match["decay"])
    if match["rate"] is not None:
        config["train"]["learning_rate"] = float(match["rate"])
    if match["width"] is not None:
        config["model"]["width"] = float(match["width"])
    if match["dataset"] is not None:
        config["data"]["root"] = f"data/maps/{match['dataset']}"
    config["data"]["eval_split"] = "val"
    return config
