"""`rsmp nav all` end to end on the `smoke` config: collect -> train -> run and its reports (rsmp_jax/nav/experiment.py)."""

import json
import os

import numpy as np
import pytest

from rsmp_jax.configs import load_config
from rsmp_jax.errors import UserError
from rsmp_jax.nav import collect, efficientnet, experiment


def _config(name):
    return load_config(f"{os.path.join(os.path.dirname(__file__), '..', 'experiments', 'nav.py')}:{name}")


def test_smoke_pipeline_writes_consistent_reports(tmp_path):
    cfg = _config("smoke")
    params = efficientnet.load_params()
    work, out = str(tmp_path / "work"), str(tmp_path / "out")
    counts = experiment.collect(cfg, work, params)
    arrays, meta = collect.load_dataset(os.path.join(work, "dataset.npz"), params, cfg["features"])
    assert counts == {"dataset.npz": len(arrays["poses"])} and len(arrays["poses"]) > 50
    assert arrays["features"].shape[1] == 2560 + 16 * 112 + 32 * 40   # "layout" pooling at 128 x 128
    splits = experiment.splits_of(arrays, cfg)
    assert all({0, 2} <= set(np.unique(sp)) for sp in splits.values())
    logs = experiment.train(cfg, work, params)
    assert set(logs) == {"prm", "rrm", "srm"} and all(log[-1]["epoch"] == cfg["heads"]["epochs"] for log in logs.values())
    summary = experiment.run(cfg, work, out, params)
    saved = json.load(open(os.path.join(out, "results.json")))
    assert {k: saved["table4"][k] for k in ("episodes", "success")} == {k: summary["table4"][k] for k in ("episodes", "success")}
    assert summary["table4"]["episodes"] == 9 * cfg["collect"]["seeds"] and len(saved["table4_runs"]) == 9 * cfg["collect"]["seeds"]
    assert 0 <= summary["table4"]["success"] <= summary["table4"]["episodes"]
    assert summary["oracle"]["table4"]["episodes"] == 9 * cfg["collect"]["seeds"]
    for head, row in summary["table3"].items():
        assert 0.0 <= row["accuracy"] <= 1.0 and row["test"] == int((splits[head] == 2).sum())
        assert 0.0 <= row["balanced_accuracy"] <= 1.0 and np.sum(row["confusion"]) == row["test"]
        assert row["majority_accuracy"] == np.mean(arrays[head][splits[head] == 2] == row["majority_class"])
    assert summary["srm_arbitrary"]["all"]["images"] == sum(summary["srm_arbitrary"][k]["images"] for k in ("near_edge", "away_from_edge"))
    for name in ("table3.md", "navigation.md", "table4_trajectories.png", "figure10_trajectories.png", "building.png",
                 "confusion_prm.png", "confusion_rrm.png", "confusion_srm.png"):
        assert os.path.getsize(os.path.join(out, name)) > 0
    table3 = open(os.path.join(out, "table3.md")).read()
    t = summary["table3"]["prm"]
    assert f"| PRM | 9 | {t['train']} / {t['val']} / {t['test']} / {t['images'] - t['train'] - t['val'] - t['test']} |" in table3
    assert "96.8" in table3
    # the evaluation heads (train split) and the deployed heads (all images) are both saved
    assert experiment.load_heads(work, params, cfg["features"], "heads_eval.npz")[1]["split_sizes"]["prm"]["test"] == t["test"]
    # Table 3 alone (rsmp nav run --table3-only): the same numbers, no closed loop
    only = experiment.run(cfg, work, str(tmp_path / "t3"), params, closed=False)
    assert only["table3"]["prm"]["accuracy"] == summary["table3"]["prm"]["accuracy"] and only["table4"] == {}
    assert os.path.isfile(str(tmp_path / "t3" / "table3.md")) and not os.path.exists(str(tmp_path / "t3" / "navigation.md"))
    # heads trained on one pooling are refused for another
    with pytest.raises(UserError, match="heads were trained on features efficientnet-lite0/.*pool-layout, not .*pool-mean"):
        experiment.load_heads(work, params, "mean")
