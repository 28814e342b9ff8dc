"""Sizing the cpu protocol's training budget on the val split (issue 11), never on test.

    rsmp train --config experiments/cpu_budget.py:m0-e6 --run-dir runs/cpu_budget-m0-e6
    rsmp eval --run-dir runs/cpu_budget-m0-e6 --split val

ARG is VARIANT-eEPOCHS: the cpu protocol's config of VARIANT (experiments/map_prediction.py) trained
for EPOCHS epochs instead of the protocol's, under its own protocol name "cpu_budget" so that its
runs never fill the cpu tables. Its eval split is val.
"""

from map_prediction import make_config


def get_config(arg=None):
    variant, sep, epochs = (arg or "m0-e3").rpartition("-e")
    if not sep or not epochs.isdigit() or int(epochs) < 1:
        raise ValueError(f"expected VARIANT-eEPOCHS (e.g. m0-e6), got {arg!r}")
    config = make_config("cpu", variant)
    config.update(name=f"cpu_budget.py:{arg}", protocol="cpu_budget")
    config["train"]["epochs"] = int(epochs)
    config["data"]["eval_split"] = "val"
    return config
