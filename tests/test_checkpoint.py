import numpy as np
import pytest

from rsmp_jax.errors import UserError
from rsmp_jax.train.checkpoint import HEADER, load_checkpoint, read_meta, save_checkpoint
from rsmp_jax.train.optim import adam


def tree():
    rng = np.random.default_rng(0)
    params = {"encoder": {"conv1": {"w": rng.normal(size=(3, 3, 2, 4)).astype(np.float32)}},
              "head": {"b": np.arange(5, dtype=np.float32)}}
    return {"params": params, "opt": adam(1e-3).init(params), "step": np.int32(7)}


def test_round_trip_is_exact_and_reads_like_the_model(tmp_path):
    path = tmp_path / "ckpt.npz"
    save_checkpoint(path, tree(), {"step": 7})
    restored, meta = load_checkpoint(path, tree())
    assert meta == {"step": 7} and read_meta(path) == {"step": 7}
    np.testing.assert_array_equal(restored["params"]["encoder"]["conv1"]["w"], tree()["params"]["encoder"]["conv1"]["w"])
    assert type(restored["opt"]).__name__ == "AdamState" and int(restored["step"]) == 7
    with np.load(path, allow_pickle=False) as npz:  # plain numpy, named keys
        assert {"params/encoder/conv1/w", "opt/mu/head/b", "opt/count", "step", HEADER} <= set(npz.files)
    assert [p.name for p in tmp_path.iterdir()] == ["ckpt.npz"]  # no temp file left


def test_truncated_or_corrupted_checkpoint_is_reported_never_loaded(tmp_path):
    path = tmp_path / "ckpt.npz"
    save_checkpoint(path, tree(), {"step": 7})
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(UserError, match="truncated or corrupted"):
        load_checkpoint(path, tree())
    flipped = bytearray(data)
    flipped[len(data) // 3] ^= 0xFF
    path.write_bytes(bytes(flipped))
    with pytest.raises(UserError, match="corrupted"):
        load_checkpoint(path, tree())
    # a well-formed zip whose arrays no longer match the recorded digest
    (tmp_path / "good.npz").write_bytes(data)
    with np.load(tmp_path / "good.npz", allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays["params/head/b"] = arrays["params/head/b"] + 1
    np.savez(tmp_path / "edited.npz", **arrays)
    with pytest.raises(UserError, match="checksum mismatch"):
        load_checkpoint(tmp_path / "edited.npz", tree())


def test_checkpoint_of_a_different_model_is_refused(tmp_path):
    path = tmp_path / "ckpt.npz"
    save_checkpoint(path, tree(), {"step": 7})
    other = tree()
    other["params"]["head"]["b"] = np.zeros(6, np.float32)
    with pytest.raises(UserError, match=r"different model \(params/head/b is float32\[5\], expected float32\[6\]"):
        load_checkpoint(path, other)
    del other["params"]["head"]
    other["opt"] = adam(1e-3).init(other["params"])
    with pytest.raises(UserError, match="different model.*unexpected"):
        load_checkpoint(path, other)
