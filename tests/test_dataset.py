"""The map dataset: shards, manifest, loader determinism and coverage, corruption, reports, mpcat40."""

import json

import numpy as np
import pytest

from rsmp_jax.classes import NUM_CLASSES
from rsmp_jax.data.manifest import make_manifest, shard_record
from rsmp_jax.files import write_json
from rsmp_jax.data.dataset import open_split
from rsmp_jax.data.mpcat40 import to_27
from rsmp_jax.data.shards import sha256, write_shard
from rsmp_jax.data.stats import write_reports
from rsmp_jax.errors import UserError

H = 8
PROTOCOL = {"name": "test", "mapping": {"map_size": H}, "sampling": "step"}


def fake_shard(first: int, n: int, rng) -> dict:
    """n samples whose first two label cells encode their index (base 27)."""
    labels = rng.integers(0, NUM_CLASSES, (n, H, H)).astype(np.uint8)
    index = np.arange(first, first + n)
    labels[:, 0, 0], labels[:, 0, 1] = index % NUM_CLASSES, index // NUM_CLASSES
    maps = rng.dirichlet(np.full(NUM_CLASSES, 0.3), size=(n, H, H))
    return {"map": maps, "labels": labels, "observed": rng.random((n, H, H)) < 0.5, "episode": index // 4,
            "step": index % 4, "scene_seed": 1_000_000 + index // 8}


@pytest.fixture()
def dataset(tmp_path):
    rng = np.random.default_rng(0)
    records, first = {}, 0
    for split, sizes in {"train": [10, 10, 10, 7], "val": [5], "test": []}.items():
        (tmp_path / split).mkdir()
        records[split] = []
        for i, n in enumerate(sizes):
            path = tmp_path / split / f"shard-{i:05d}.npz"
            arrays = fake_shard(first, n, rng)
            first += n
            write_shard(path, arrays)
            records[split].append(shard_record(path, {k: np.asarray(v) for k, v in arrays.items()}))
    manifest = make_manifest(PROTOCOL, "sim", records)
    write_json(tmp_path / "manifest.json", manifest)
    return tmp_path


def indices(batch):
    return batch["labels"][:, 0, 0].astype(int) + NUM_CLASSES * batch["labels"][:, 0, 1]


def test_batches_have_the_contract_shapes_and_cover_an_epoch(dataset):
    split = open_split(str(dataset), "train")
    assert split.num_maps == 37 and split.map_shape == (H, H, NUM_CLASSES)
    batches = list(split.batches(4, seed=0, epoch=0))
    assert len(batches) == 9  # 37 // 4, last partial batch dropped
    b = batches[0]
    assert b["map"].shape == (4, H, H, NUM_CLASSES) and b["map"].dtype == np.float32
    assert b["labels"].shape == (4, H, H) and b["labels"].dtype == np.int32
    assert b["observed"].shape == (4, H, H) and b["observed"].dtype == bool
    np.testing.assert_allclose(b["map"].sum(-1), 1.0, atol=1e-6)
    seen = np.concatenate([indices(b) for b in split.batches(4, seed=0, epoch=0, drop_last=False)])
    assert sorted(seen) == list(range(37))  # every sample exactly once


def test_batches_are_deterministic_by_seed_and_epoch(dataset):
    split = open_split(str(dataset), "train")
    order = lambda seed, epoch: np.concatenate([indices(b) for b in split.batches(5, seed=seed, epoch=epoch)])
    np.testing.assert_array_equal(order(1, 2), order(1, 2))
    assert not np.array_equal(order(1, 2), order(1, 3)) and not np.array_equal(order(1, 2), order(2, 2))
    plain = np.concatenate([indices(b) for b in split.batches(5, 0, 0, shuffle=False, drop_last=False)])
    np.testing.assert_array_equal(plain, np.arange(37))
    val = open_split(str(dataset), "val")
    assert [len(b["map"]) for b in val.batches(2, 0, 0, shuffle=False, drop_last=False)] == [2, 2, 1]
    assert list(open_split(str(dataset), "test").batches(2, 0, 0)) == []


def test_stored_maps_round_trip_within_float16(dataset):
    rng = np.random.default_rng(0)
    expected = fake_shard(0, 10, rng)["map"]
    got = next(open_split(str(dataset), "train").batches(10, 0, 0, shuffle=False))["map"]
    np.testing.assert_allclose(got, expected, atol=1e-3)


def test_corrupt_or_missing_data_is_a_user_error(dataset):
    with pytest.raises(UserError, match="no split 'nope'"):
        open_split(str(dataset), "nope")
    shard = dataset / "train" / "shard-00001.npz"
    data = bytearray(shard.read_bytes())
    data[len(data) // 2] ^= 0xFF
    shard.write_bytes(bytes(data))
    with pytest.raises(UserError, match="shard-00001.npz: checksum mismatch"):
        open_split(str(dataset), "train")
    shard.unlink()
    with pytest.raises(UserError, match="shard-00001.npz: missing shard"):
        open_split(str(dataset), "train")
    manifest = json.loads((dataset / "manifest.json").read_text())
    manifest["map_shape"] = [H, H, 40]
    (dataset / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(UserError, match="map_shape \\[8, 8, 40\\]"):
        open_split(str(dataset), "val")
    (dataset / "manifest.json").write_text("{not json")
    with pytest.raises(UserError, match="manifest.json: corrupt manifest"):
        open_split(str(dataset), "val")
    with pytest.raises(UserError, match="no manifest"):
        open_split(str(dataset / "elsewhere"), "val")


def test_reports_are_written(dataset):
    manifest = json.loads((dataset / "manifest.json").read_text())
    write_reports(dataset, manifest)
    table = (dataset / "stats.md").read_text()
    assert "| 17 | free_space |" in table and "| train | 37 |" in table
    for name in ("stats.png", "preview.png"):
        assert (dataset / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    counts = np.array(manifest["splits"]["val"]["stats"]["class_cells"])
    assert counts.sum() == 5 * H * H


def test_mpcat40_table_is_l2ms():
    # L2M's label_conversion_40_27, ids 0..40 (docs/mapping.md)
    l2m = [0, 15, 17, 1, 2, 3, 18, 19, 4, 15, 5, 6, 16, 20, 7, 8, 17, 17, 9, 21, 22, 16, 10, 11, 15, 12, 13, 23,
           16, 16, 16, 16, 16, 24, 25, 16, 16, 14, 26, 16, 16]
    np.testing.assert_array_equal(to_27(np.arange(41)), l2m)
    assert to_27(np.array([[-1, 41]])).tolist() == [[0, 0]]
    with pytest.raises(ValueError, match="mpcat40 ids"):
        to_27(np.array([42]))


def test_a_shard_of_the_wrong_shape_is_refused_at_open(dataset):
    manifest = json.loads((dataset / "manifest.json").read_text())
    rng = np.random.default_rng(1)
    arrays = fake_shard(0, 5, rng)
    arrays["map"] = arrays["map"][..., :20]  # 20 classes, not 27
    path = dataset / "val" / "shard-00000.npz"
    write_shard(path, arrays)
    manifest["splits"]["val"]["shards"][0].update(sha256=sha256(path), bytes=path.stat().st_size)
    write_json(dataset / "manifest.json", manifest)
    with pytest.raises(UserError, match="shard-00000.npz: map is float16\\[5, 8, 8, 20\\], expected float16\\[5, 8, 8, 27\\]"):
        open_split(str(dataset), "val")


def test_sampled_steps_and_the_cpu_protocol_sizes():
    from rsmp_jax.data.plan import load_protocol, sampled_steps, sim_plan

    base = {"name": "t", "sampling": "step"}
    assert sampled_steps(base, 5) == [0, 1, 2, 3, 4]
    assert sampled_steps({**base, "sampling": "end"}, 5) == [4]
    assert sampled_steps({**base, "sampling": "last", "last_steps": 4}, 10) == [6, 7, 8, 9]
    assert sampled_steps({**base, "sampling": "last", "last_steps": 4}, 2) == [0, 1]
    with pytest.raises(UserError, match="last_steps"):
        sampled_steps({**base, "sampling": "last"}, 10)
    with pytest.raises(UserError, match="sampling must be one of"):
        sampled_steps({**base, "sampling": "first"}, 10)
    cpu = load_protocol("cpu")  # issue 11: many houses, >= 1,000 test maps, later steps only
    houses = {split: len({e["scene_seed"] for task in sim_plan(cpu, split) for e in task})
              for split in ("train", "val", "test")}
    assert houses["train"] >= 400 and houses["val"] >= 60 and houses["test"] >= 100
    assert cpu["maps"]["test"] >= 1000 and sampled_steps(cpu, cpu["sim"]["steps"]) == [6, 7, 8, 9]
