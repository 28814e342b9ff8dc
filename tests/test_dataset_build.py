"""`build-dataset` end to end on the smoke protocol (simulated episodes): counts, agreement of
the accumulated maps with the ground truth on observed cells, determinism and resuming."""

import json
import shutil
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


def test_build_dataset_for_a_config_builds_its_data_root_once(smoke, tmp_path, monkeypatch, capsys):
    """`rsmp build-dataset --for CONFIG`: the protocol is the data root's name (data/maps/<protocol>),
    nothing is built once the root holds a manifest, and a root naming no protocol is refused."""
    from rsmp_jax import cli
    from rsmp_jax.data import build

    experiments = Path(__file__).resolve().parents[1] / "experiments"
    shutil.copy(experiments / "map_prediction.py", tmp_path)  # the config's sibling, not left in sys.modules
    config = tmp_path / "exp.py"
    config.write_text("from map_prediction import make_config\n\n\ndef get_config(arg=None):\n"
                      "    c = make_config('smoke', 'm0')\n    c['data']['root'] = arg\n    return c\n")
    built = []
    monkeypatch.setattr(build, "build_dataset", lambda protocol, out, source, workers: built.append(
        (protocol["name"], out, workers)) or json.loads((smoke[0] / "manifest.json").read_text()))
    wide = tmp_path / "maps" / "smoke"
    assert cli.main(["build-dataset", "--for", f"{config}:{wide}", "--workers", "2"]) == 0
    assert built == [("smoke", str(wide), 2)]
    shutil.copytree(smoke[0], wide, dirs_exist_ok=True)
    assert cli.main(["build-dataset", "--for", f"{config}:{wide}"]) == 0
    assert len(built) == 1 and "already holds a finished dataset" in capsys.readouterr().out
    assert cli.main(["build-dataset", "--for", f"{config}:{tmp_path / 'elsewhere'}"]) == 2
    err = capsys.readouterr().err
    assert "does not name a dataset protocol" in err and len(built) == 1
    assert f"`rsmp build-dataset --protocol P --out {tmp_path / 'elsewhere'}` (P a protocol of" in err
    from rsmp_jax.data.dataset import build_command  # another protocol file travels with it

    protocols = experiments / "datasets.py"
    assert build_command(wide, protocols) == (f"`rsmp build-dataset --protocol smoke --protocols {protocols} "
                                              f"--out {wide} --workers 2`")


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


@pytest.fixture(scope="module")
def campaign(smoke, tmp_path_factory):
    """The smoke campaign in two parts, as `make ablation` runs it: no_prediction, then m0 seed 0 (the
    one trained run of these tests, shared by the ship, predict and figure tests)."""
    from rsmp_jax.campaign.ablation import run_ablation

    out, _, _ = smoke
    root = tmp_path_factory.mktemp("campaign")
    repo = Path(__file__).resolve().parents[1] / "experiments"
    experiments = root / "experiments"
    experiments.mkdir()
    (experiments / "map_prediction.py").write_text(  # the real tables and variants, data in the fixture's dataset
        f"exec(open({str(repo / 'map_prediction.py')!r}).read())\nPROTOCOLS['smoke']['data'] = {str(out)!r}\n")
    (experiments / "smoke.py").write_text((repo / "smoke.py").read_text())
    paths = {"experiments": experiments, "runs": root / "runs", "records": root / "records", "results": root / "results"}
    parts = []
    for variants in (("no_prediction",), ("m0",)):
        written = run_ablation("smoke", paths["runs"], experiments=experiments, out_dir=paths["results"],
                               records=paths["records"], seeds=(0, 1) if variants == ("no_prediction",) else (0,),
                               variants=variants, progress=False)
        parts.append({p.name: p.read_bytes() for p in written})
    return paths, parts


def test_ablation_in_parts_writes_records_that_rebuild_the_tables(campaign):
    from rsmp_jax.campaign.ablation import plan_runs
    from rsmp_jax.configs import load_attribute
    from rsmp_jax.eval.tables import write_tables

    paths, (first, second) = campaign
    experiments, records, results = paths["experiments"], paths["records"], paths["results"]
    planned = plan_runs("smoke", experiments, (0, 1), ("m0", "no_prediction"))
    assert [(v, s) for v, s, _ in planned] == [("m0", 0), ("m0", 1), ("no_prediction", 0)]
    assert [c["train"]["seed"] for _, _, c in planned] == [0, 1, 0]
    with pytest.raises(UserError, match="--variants: unknown m9"):
        plan_runs("smoke", experiments, (0,), ("m9",))
    with pytest.raises(UserError, match="--seeds"):
        plan_runs("smoke", experiments, (), None)
    assert sorted(p.name for p in (records / "smoke-no_prediction-s0").iterdir()) == [
        "config.json", "metrics-test.json", "metrics-test.md"]
    comparison = first["comparison.md"].decode()
    assert "[smoke-no_prediction-s0](runs/" not in comparison and "../records/smoke-no_prediction-s0" in comparison
    assert "- RSMPNet > L2M > SSCNav > No Prediction: not run (m0, m5, sscnav missing)" in comparison
    # a trained variant: its val curve (scored at the run's checkpoints) travels with the record
    curve = [json.loads(line) for line in (records / "smoke-m0-s0" / "curve-val.jsonl").read_text().splitlines()]
    assert [point["step"] for point in curve] == [6] and 0 < curve[0]["all_mIoU"] < 1  # 24 maps / batch 4
    assert second["ablation-curves.png"][:4] == b"\x89PNG" and "ablation-curves.png" not in first
    assert "![ablation-curves.png](ablation-curves.png)" in second["ablation.md"].decode()  # shown under the table
    # the records alone rebuild the tables, byte for byte, in another folder (a fresh clone)
    again = write_tables(load_attribute(experiments / "map_prediction.py", "TABLES"), records, "smoke",
                         results.parent / "rebuilt")
    assert {p.name: p.read_bytes() for p in again} == second


def test_ablation_status_says_where_each_run_stands(campaign):
    """`rsmp ablation --status`: done (from the run or only its record), stopped (a log, nobody
    training it: a lock file of a dead process is stale), running (a live process's lock) with its
    time left at its logged speed, not started."""
    import os
    import socket
    import subprocess

    from rsmp_jax.campaign.status import campaign_status, status_table

    paths, _ = campaign
    status = lambda: {r.name: r for r in campaign_status("smoke", paths["runs"], experiments=paths["experiments"],
                                                        records=paths["records"], seeds=(0, 1),
                                                        variants=("m0", "no_prediction"))}
    rows = status()
    assert [rows[n].state for n in ("smoke-m0-s0", "smoke-m0-s1", "smoke-no_prediction-s0")] == ["done", "not started", "done"]
    assert rows["smoke-m0-s0"].step == rows["smoke-m0-s0"].total == 6  # 24 maps / batch 4, 1 epoch
    want = json.loads((paths["records"] / "smoke-m0-s0" / "metrics-test.json").read_text())["all"]["mIoU"]
    assert rows["smoke-m0-s0"].test_miou == pytest.approx(100 * want)
    run = paths["runs"] / "smoke-m0-s1"
    run.mkdir()
    (run / "log.jsonl").write_text("".join(json.dumps({"step": s, "maps_per_s": 2.0}) + "\n" for s in (1, 2)))
    gone = subprocess.Popen(["true"])  # a pid that has exited
    gone.wait()
    lock = {"pid": gone.pid, "host": socket.gethostname(), "command": "rsmp ablation", "since": 0}
    (run / ".lock").write_text(json.dumps(lock))
    stopped = status()["smoke-m0-s1"]
    assert (stopped.state, stopped.step, stopped.holder) == ("stopped", 2, None)
    assert stopped.minutes_left == pytest.approx((6 - 2) * 4 / 2.0 / 60)  # 4 steps of batch 4 at 2 maps/s
    record = paths["records"] / "smoke-m0-s1"  # an earlier run's committed record: this run trains it again
    shutil.copytree(paths["records"] / "smoke-m0-s0", record)
    again = status()["smoke-m0-s1"]
    assert (again.state, again.step) == ("stopped", 2) and again.test_miou == pytest.approx(100 * want)
    shutil.rmtree(record)
    (run / ".lock").write_text(json.dumps(dict(lock, pid=os.getpid())))
    running = status()["smoke-m0-s1"]
    assert running.state == "running" and running.holder["pid"] == os.getpid()
    table = status_table(list(status().values()))
    assert f"| smoke-m0-s1 | running (pid {os.getpid()} on" in table and "| 2 / 6 | 2.0 | 0 | - |" in table
    assert "2 done, 1 running, 0 stopped, 0 not started of 3 runs" in table
    shutil.rmtree(run)  # the campaign's other tests see it as it was


def test_a_stopped_run_ends_the_ablation_untested_and_unrecorded(campaign, monkeypatch, capsys):
    """SIGTERM during `rsmp ablation`: the shell's exit code, one line saying how to resume, and no test
    evaluation, record or tables from the unfinished run (a record would enter the committed tables)."""
    import rsmp_jax.campaign.ablation as ablation
    from rsmp_jax.cli import main

    paths, _ = campaign
    monkeypatch.setattr(ablation, "train", lambda config, run_dir, **_: {"step": 2, "total_steps": 6, "stopped": "SIGTERM"})
    monkeypatch.setattr(ablation, "evaluate_run", lambda *a, **k: pytest.fail("an unfinished run was tested"))
    monkeypatch.setattr(ablation, "write_tables", lambda *a, **k: pytest.fail("tables written after a stop"))
    argv = ["ablation", "--protocol", "smoke", "--runs", str(paths["runs"]), "--experiments", str(paths["experiments"]),
            "--records", str(paths["records"]), "--out", str(paths["results"]), "--seeds", "3", "--variants", "m0",
            "--no-progress"]
    assert main(argv) == 143
    assert "smoke-m0-s3: stopped (SIGTERM) at step 2 of 6, checkpoint saved; nothing tested or recorded" in capsys.readouterr().err
    assert not (paths["records"] / "smoke-m0-s3").exists()


def test_figures_8_and_9_come_from_the_run_directories_and_the_tables_link_them(campaign, capsys):
    """`rsmp figures` draws from run directories with checkpoints (here only L2M = m0 is trained, so the
    methods are narrowed to it); the comparison table then shows both figures, and none before."""
    from rsmp_jax.campaign.figures import comparison_figure, episode_figure
    from rsmp_jax.configs import load_attribute
    from rsmp_jax.eval.figures import PANELS
    from rsmp_jax.eval.tables import write_tables

    paths, (_, second) = campaign
    out = paths["results"].parent / "figures"
    (figure8, _), (figure9, _) = PANELS
    assert "figure8" not in second["comparison.md"].decode()
    comparison_figure(paths["runs"], "smoke", out / figure8, methods=(("L2M", "m0"),))
    episode_figure(paths["runs"], "smoke", out / figure9, variant="m0")
    for name in (figure8, figure9):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(UserError, match="no trained run .*VARIANTS=m5 SEEDS=0"):
        episode_figure(paths["runs"], "smoke", out / figure9)  # M5 was not trained
    write_tables(load_attribute(paths["experiments"] / "map_prediction.py", "TABLES"), paths["records"], "smoke", out)
    comparison = (out / "comparison.md").read_text()
    assert f"![{figure8}]({figure8})" in comparison and f"![{figure9}]({figure9})" in comparison
    assert figure8 not in (out / "ablation.md").read_text()


def test_figures_read_a_run_without_its_checkpoint_from_the_shipped_model_only_when_that_is_its_final_one(
        tmp_path, monkeypatch):
    from rsmp_jax.campaign.figures import _run_dir
    from rsmp_jax.eval import shipped
    from rsmp_jax.train.checkpoint import save_checkpoint

    monkeypatch.setattr(shipped, "SHIPPED", tmp_path / "pretrained")
    runs = tmp_path / "runs"
    with pytest.raises(UserError, match="smoke-m5-s0: no trained run"):
        _run_dir(runs, "smoke", "m5", 0)  # none shipped
    (tmp_path / "pretrained").mkdir()
    save_checkpoint(tmp_path / "pretrained" / "model.npz", {"params": {"w": np.zeros(2)}},
                    {"step": 6, "total_steps": 6, "run": "smoke-m5-s0"})
    assert _run_dir(runs, "smoke", "m5", 0) == tmp_path / "pretrained"
    with pytest.raises(UserError, match="smoke-m5-s1: no trained run"):
        _run_dir(runs, "smoke", "m5", 1)  # another run
    (runs / "smoke-m5-s0").mkdir(parents=True)
    (runs / "smoke-m5-s0" / "checkpoint.npz").write_bytes(b"")
    assert _run_dir(runs, "smoke", "m5", 0) == runs / "smoke-m5-s0"  # the run's own checkpoint first
    (runs / "smoke-m5-s1").mkdir()
    save_checkpoint(runs / "smoke-m5-s1" / "model.npz", {"params": {"w": np.zeros(2)}},
                    {"step": 6, "total_steps": 6, "run": "smoke-m5-s1"})
    assert _run_dir(runs, "smoke", "m5", 1) == runs / "smoke-m5-s1"  # a model folder (`rsmp ship --out`)

def test_a_shipped_run_predicts_as_its_run_directory(campaign, tmp_path, monkeypatch, capsys):
    """`rsmp ship` installs params + batch-norm state (no optimiser moments) with config, metrics and
    provenance; `rsmp predict` without --run-dir then uses it and gives the run's probabilities bit for
    bit; with none installed it says so in one line; unfinished or unevaluated runs are refused."""
    import shutil

    from rsmp_jax.cli import main
    from rsmp_jax.eval import shipped
    from rsmp_jax.train.checkpoint import read_meta, save_checkpoint

    paths, _ = campaign
    run = paths["runs"] / "smoke-m0-s0"
    shard = next((Path(json.loads((run / "config.json").read_text())["data"]["root"]) / "test").glob("*.npz"))
    monkeypatch.setattr(shipped, "SHIPPED", tmp_path / "pretrained")
    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    assert main(["predict", str(shard)]) == 2
    assert "no shipped model is installed" in capsys.readouterr().err and not (tmp_path / "predictions").exists()

    unevaluated = tmp_path / "unevaluated"
    shutil.copytree(run, unevaluated)
    (unevaluated / "metrics-test.json").unlink()
    assert main(["ship", "--run-dir", str(unevaluated)]) == 2
    assert "no test metrics of step 6; evaluate it first" in capsys.readouterr().err
    unfinished = tmp_path / "unfinished"
    shutil.copytree(run, unfinished)
    with np.load(run / "checkpoint.npz", allow_pickle=False) as npz:
        arrays = {name: npz[name] for name in npz.files if name != "__header__"}
    save_checkpoint(unfinished / "checkpoint.npz", arrays, {**read_meta(run / "checkpoint.npz"), "total_steps": 12})
    assert main(["ship", "--run-dir", str(unfinished)]) == 2
    assert "the run is unfinished (step 6 of 12); finish it first" in capsys.readouterr().err
    assert main(["ship", "--run-dir", str(paths["runs"] / "smoke-no_prediction-s0")]) == 2
    assert "has nothing trained" in capsys.readouterr().err
    assert not (tmp_path / "pretrained").exists()

    assert main(["ship", "--run-dir", str(run)]) == 0
    assert "installed" in capsys.readouterr().out
    files = sorted(p.name for p in (tmp_path / "pretrained").iterdir())
    assert files == ["README.md", "config.json", "metrics-test.json", "model.npz"]
    assert "smoke-m0-s0" in (tmp_path / "pretrained" / "README.md").read_text()
    assert (tmp_path / "pretrained" / "config.json").read_text() == (run / "config.json").read_text()
    with np.load(tmp_path / "pretrained" / "model.npz", allow_pickle=False) as npz:
        names = npz.files
    assert names and all(n.startswith(("params/", "state/")) or n == "__header__" for n in names)
    assert read_meta(tmp_path / "pretrained" / "model.npz")["run"] == "smoke-m0-s0"

    assert main(["predict", str(shard), "--count", "2"]) == 0  # the shipped model, output in ./predictions
    assert main(["predict", "--run-dir", str(run), str(shard), "--count", "2", "--out", "run.png",
                 "--beside", "shipped"]) == 0
    with np.load(tmp_path / "predictions" / f"{shard.stem}.npz", allow_pickle=False) as a, \
            np.load(tmp_path / "run.npz", allow_pickle=False) as b:
        np.testing.assert_array_equal(a["probabilities"], b["probabilities"])
    assert main(["predict", str(shard), "--beside", "shipped"]) == 2
    assert "a model given twice" in capsys.readouterr().err
    # CHUNK maps a call, the last padded: each map's logits as if predicted alone
    from rsmp_jax.eval.figures import read_maps
    from rsmp_jax.eval.predict import CHUNK, load_predictor

    maps = read_maps(shard)["map"][:CHUNK + 1]
    _, predict = load_predictor(run)
    together = predict(maps)
    assert together.shape == maps.shape
    for k in (0, CHUNK - 1, CHUNK):
        np.testing.assert_allclose(together[k], predict(maps[k:k + 1])[0], atol=1e-5)
