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


def test_ablation_in_parts_writes_records_that_rebuild_the_tables(smoke, tmp_path):
    from rsmp_jax.campaign.ablation import plan_runs, run_ablation
    from rsmp_jax.configs import load_attribute
    from rsmp_jax.eval.tables import write_tables

    out, _, _ = smoke
    repo = Path(__file__).resolve().parents[1] / "experiments"
    experiments = tmp_path / "experiments"
    experiments.mkdir()
    (experiments / "map_prediction.py").write_text(  # the real tables and variants, data in the fixture's dataset
        f"exec(open({str(repo / 'map_prediction.py')!r}).read())\nPROTOCOLS['smoke']['data'] = {str(out)!r}\n")
    (experiments / "smoke.py").write_text((repo / "smoke.py").read_text())
    planned = plan_runs("smoke", experiments, (0, 1), ("m0", "no_prediction"))
    assert [(v, s) for v, s, _ in planned] == [("m0", 0), ("m0", 1), ("no_prediction", 0)]
    assert [c["train"]["seed"] for _, _, c in planned] == [0, 1, 0]
    with pytest.raises(UserError, match="--variants: unknown m9"):
        plan_runs("smoke", experiments, (0,), ("m9",))
    with pytest.raises(UserError, match="--seeds"):
        plan_runs("smoke", experiments, (), None)
    records, results = tmp_path / "records", tmp_path / "results"
    written = run_ablation("smoke", tmp_path / "runs", experiments=experiments, out_dir=results, records=records,
                           seeds=(0, 1), variants=("no_prediction",), progress=False)
    assert sorted(p.name for p in (records / "smoke-no_prediction-s0").iterdir()) == [
        "config.json", "metrics-test.json", "metrics-test.md"]
    comparison = (results / "comparison.md").read_text()
    assert "[smoke-no_prediction-s0](runs/" not in comparison and "../records/smoke-no_prediction-s0" in comparison
    assert "- RSMPNet > L2M > SSCNav > No Prediction: not run (m0, m5, sscnav missing)" in comparison
    before = {p.name: p.read_bytes() for p in written}
    again = write_tables(load_attribute(experiments / "map_prediction.py", "TABLES"), records, "smoke", results)
    assert {p.name: p.read_bytes() for p in again} == before
    # a trained variant: its val curve (scored at the run's checkpoints) travels with the record
    run_ablation("smoke", tmp_path / "runs", experiments=experiments, out_dir=results, records=records,
                 seeds=(0,), variants=("m0",), progress=False)
    curve = [json.loads(line) for line in (records / "smoke-m0-s0" / "curve-val.jsonl").read_text().splitlines()]
    assert [point["step"] for point in curve] == [6] and 0 < curve[0]["all_mIoU"] < 1  # 24 maps / batch 4
    assert (results / "ablation-curves.png").read_bytes()[:4] == b"\x89PNG"
