"""`build-dataset` end to end on the smoke protocol (simulated episodes): counts, agreement of
the accumulated maps with the ground truth on observed cells, determinism and resuming."""

import json
from pathlib import Path

import numpy as np
import pytest

from rsmp_jax.data.build import build_dataset
from rsmp_jax.data.dataset import open_split
from rsmp_jax.errors import UserError
from rsmp_jax.data.plan import load_protocol


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke")
    protocol = load_protocol("smoke")
    return out, protocol, build_dataset(protocol, out)


def test_smoke_dataset_has_the_protocol_counts_and_matches_ground_truth(smoke):
    out, protocol, manifest = smoke
    for split, count in protocol["maps"].items():
        assert manifest["splits"][split]["num_maps"] == count
        assert open_split(str(out), split).num_maps == count
    train, test = manifest["splits"]["train"], manifest["splits"]["test"]
    assert not set(train["scene_seeds"]) & set(test["scene_seeds"])
    # The accumulated map's argmax agrees with the scene's map on the cells it has observed.
    agreement = [s["stats"]["observed_agreement"] for s in manifest["splits"].values()]
    print("observed-cell agreement per split:", agreement)
    assert min(agreement) > 0.8
    batch = next(open_split(str(out), "train").batches(8, seed=0, epoch=0))
    observed = batch["observed"]
    assert 0.02 < observed.mean() < 0.9
    np.testing.assert_allclose(batch["map"][~observed], 1 / 27, atol=1e-3)  # unobserved = uniform (float16)
    assert batch["map"][observed].max(-1).mean() > 0.5


def test_rebuild_resumes_and_is_deterministic(smoke):
    out, protocol, manifest = smoke
    lost = out / "train" / "shard-00001.npz"
    before = lost.read_bytes()
    lost.unlink()  # as if killed while writing it
    (out / "train" / "shard-00002.json").write_text("{broken")
    again = build_dataset(protocol, out)
    assert lost.read_bytes() == before
    assert json.dumps(again["splits"]) == json.dumps(manifest["splits"])
    with pytest.raises(UserError, match="another protocol"):
        build_dataset({**protocol, "maps": {"train": 4, "val": 2, "test": 2}}, out)


def test_code_fingerprint_counts_code_not_docs(tmp_path):
    import shutil

    from rsmp_jax.data.build import SAMPLE_CODE, code_fingerprint

    package = Path(__file__).resolve().parents[1] / "rsmp_jax"
    for name in SAMPLE_CODE:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(package / name, tmp_path / name)
    assert code_fingerprint(tmp_path) == code_fingerprint()
    agent = tmp_path / "sim" / "agent.py"
    source = agent.read_text()
    agent.write_text(source.replace('"""', '"""A reworded docstring. ', 1) + "\n# a comment\n")
    assert code_fingerprint(tmp_path) == code_fingerprint()
    agent.write_text(source + "\nEXTRA = 1\n")
    assert code_fingerprint(tmp_path) != code_fingerprint()
