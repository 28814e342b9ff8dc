"""The relational control benchmark (issue 31, docs/control.md): the rule holds in every generated
map (checked by brute force), its maps go through build-dataset and the loader unchanged, the
evaluator scores the rule cells, and the oracle reaches its ceiling."""

import numpy as np
import pytest

from rsmp_jax.data.build import build_dataset
from rsmp_jax.data.control import SPLIT_SEEDS, control_map, control_rule
from rsmp_jax.data.control_protocols import check_control_protocol, find_control_protocol, rule_violations
from rsmp_jax.data.dataset import open_split
from rsmp_jax.data.shards import read_shard
from rsmp_jax.errors import UserError


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("control")
    protocol = find_control_protocol("control_smoke")
    return out, protocol, build_dataset(protocol, out)


def every_map(out, manifest):
    for split, entry in manifest["splits"].items():
        for shard in entry["shards"]:
            arrays = read_shard(out / split / shard["file"], tuple(manifest["map_shape"]))
            for i in range(len(arrays["map"])):
                yield arrays["map"][i].astype(np.float32), arrays["labels"][i], arrays["observed"][i]


def test_the_rule_holds_in_every_built_map_and_the_loader_reads_them(smoke):
    out, protocol, manifest = smoke
    assert manifest["source"] == "control" and manifest["rule"] == control_rule(protocol)
    count = 0
    for probs, labels, observed in every_map(out, manifest):
        assert rule_violations(probs, labels, observed, manifest["rule"]) == []
        count += 1
    assert count == sum(protocol["maps"].values())
    batch = next(open_split(str(out), "train").batches(8, seed=0, epoch=0))
    assert batch["map"].shape == (8, 64, 64, 27) and 0.05 < batch["observed"].mean() < 0.3
    assert batch["map"][batch["observed"]].max(-1).mean() > 0.7  # accumulated, not one-hot, not uniform


@pytest.mark.parametrize("placement", ["centre", "mirror"])
def test_the_rule_holds_in_generated_maps_and_hidden_classes_are_balanced(placement):
    protocol = {**find_control_protocol("control"), "placement": placement}
    rule = control_rule(protocol)
    hidden = []
    for seed in range(SPLIT_SEEDS["val"], SPLIT_SEEDS["val"] + 60):
        sample = control_map(protocol, seed)
        assert rule_violations(sample["map"], sample["labels"], sample["observed"], rule) == []
        hidden.append(next(h for h in rule["hidden_classes"] if (sample["labels"] == h).any()))
    counts = np.bincount(hidden, minlength=27)[rule["hidden_classes"]]
    assert counts.min() >= 3, counts  # each of the six hidden classes turns up (10 expected of each)
    again = control_map(protocol, SPLIT_SEEDS["val"])  # deterministic in (protocol, seed)
    np.testing.assert_array_equal(again["map"], control_map(protocol, SPLIT_SEEDS["val"])["map"])


def test_the_checker_catches_broken_maps():
    protocol = find_control_protocol("control")
    rule = control_rule(protocol)
    sample = control_map(protocol, 7)
    probs, labels, observed = sample["map"], sample["labels"].astype(np.int64), sample["observed"]
    key = next(k for k in rule["key_classes"] if (labels == k).any())
    found = next(h for h in rule["hidden_classes"] if (labels == h).any())
    other = next(h for h in rule["hidden_classes"] if h != found)
    def says(words, labels=labels, observed=observed):
        return any(words in message for message in rule_violations(probs, labels, observed, rule))

    assert says("the table says", labels=np.where(labels == found, other, labels))
    assert says("not wholly observed", observed=observed & (labels != key))
    assert says("hidden object is observed", observed=observed | (labels == found))
    near, unseen = labels.copy(), observed.copy()
    beside = tuple(np.argwhere(labels == key)[0] + (0, -1))  # the cell left of the key's top-left one
    near[beside], unseen[beside] = found, False
    assert says("apart", labels=near, observed=unseen)
    assert not rule_violations(probs, labels, observed, rule)


def test_bad_control_protocols_are_refused_in_one_line():
    protocol = find_control_protocol("control")
    for change, words in (({"table": {"bed": "sofa", "toilet": "sofa"}}, "one-to-one"),
                          ({"table": {"bed": "bathtub", "toilet": "bed"}}, "distinct"),
                          ({"placement": "corner"}, "placement"),
                          ({"min_distance": 60}, "no key position")):
        with pytest.raises(UserError, match=words):
            check_control_protocol({**protocol, **change}, "--protocol x")
    assert find_control_protocol("cpu") is None and find_control_protocol("no_such") is None


@pytest.fixture(scope="module")
def references(smoke):
    from rsmp_jax.eval.control import reference_record

    record = reference_record(smoke[0], splits=("val",))  # one split: three compilations, not six
    return {**record, "test": record["val"]}


def test_the_evaluator_scores_rule_cells_and_the_oracle_reaches_its_ceiling(smoke, references):
    out, protocol, manifest = smoke
    rule = manifest["rule"]
    labels = np.concatenate([read_shard(out / "val" / s["file"], (64, 64, 27))["labels"]
                             for s in manifest["splits"]["val"]["shards"]])
    rule_cells = np.isin(labels, rule["hidden_classes"])
    result = references["val"]
    for name in ("oracle", "local_only", "no_prediction"):
        assert result[name]["rule"]["cells"] == rule_cells.sum()
    assert result["oracle"]["rule"]["pixel_acc"] == 1.0 and result["oracle"]["unobserved"]["pixel_acc"] == 1.0
    assert result["local_only"]["rule"]["pixel_acc"] == pytest.approx((labels[rule_cells] == result["guess"]).mean())
    assert result["no_prediction"]["rule"]["pixel_acc"] == 0.0  # uniform cells' argmax is void
    assert result["oracle"]["all"]["mIoU"] > result["local_only"]["all"]["mIoU"] > result["no_prediction"]["all"]["mIoU"]


def test_steps_to_threshold_and_the_control_table(references, tmp_path):
    import json

    from rsmp_jax.eval.control import control_curves, control_table, steps_to_threshold

    curve = [{"step": 50, "rule_pixel_acc": 0.2}, {"step": 150, "rule_pixel_acc": 0.95},
             {"step": 100, "rule_pixel_acc": 0.9}]
    assert steps_to_threshold(curve, 1.0) == 100 and steps_to_threshold(curve, 1.0, fraction=0.99) is None
    assert not control_curves(references, tmp_path, tmp_path / "none.png")  # no run yet: nothing drawn
    assert not (tmp_path / "none.png").exists()
    for protocol, seed, last in (("control", 0, 0.95), ("control", 1, 0.5), ("control_5x", 0, 0.2)):
        run = tmp_path / f"{protocol}-m0-s{seed}"
        run.mkdir()
        (run / "config.json").write_text(json.dumps({"protocol": protocol, "variant": "m0", "train": {"seed": seed}}))
        metrics = {**references["test"]["oracle"], "step": 1400 if protocol == "control" else 7000}
        (run / "metrics-test.json").write_text(json.dumps(metrics))
        (run / "curve-val.jsonl").write_text("".join(json.dumps({**p, "rule_pixel_acc": min(p["rule_pixel_acc"], last)})
                                                     + "\n" for p in curve))
    table = control_table(references, tmp_path)
    assert "| Oracle (the rule: the ceiling) | - | " in table
    assert control_curves(references, tmp_path, tmp_path / "curves.png") and (tmp_path / "curves.png").stat().st_size
    assert "| m0 | 7,000 | 1 | " in table and table.index("| m0 | 1,400 | 2 | ") < table.index("| m0 | 7,000 | 1 | ")
    row = next(line for line in table.splitlines() if line.startswith("| m0 | 1,400 | 2 | "))
    # rule-cell acc, steps to 0.5 and 0.9 x the oracle per seed, the last val point per seed (and the mean ± std
    # of the last 10, here all 3: 20, 90, 95 and 20, 50, 50)
    assert row.endswith(" ± 0.00 | 100.00 ± 0.00 | 100, 100 | 100, never | 95.00 (68.33 ± 41.93), "
                        "50.00 (40.00 ± 17.32) |")
    assert f"| {100 * references['test']['oracle']['all']['mIoU']:.2f} ± 0.00 |" in row
