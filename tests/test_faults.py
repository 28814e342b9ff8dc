"""Faults and bad input (issue 9): run-directory locks, half-written logs, leftover temporaries,
config values out of range, checkpoints of another config, duplicate stamps, outlier poses.
Each test reproduces a defect of the code before the fix."""

import contextlib
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from test_train import ArraySplit, Interrupted, InterruptingSplit, make_config, make_split, read_state, tiny_model

from rsmp_jax.errors import UserError
from rsmp_jax.train import rundir
from rsmp_jax.train.loop import fit, load_trained

HOLDER = """
import sys
from rsmp_jax.locks import hold
with hold(sys.argv[1], "run directory"):
    print("holding", flush=True)
    sys.stdin.read()
"""


def dead_pid() -> int:
    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    return process.pid


@contextlib.contextmanager
def held(folder, script: str = HOLDER):
    """Another process (running `script`) holding `folder`'s lock for the `with` block; yields its pid."""
    holder = subprocess.Popen([sys.executable, "-c", script, str(folder)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "holding\n"
        yield holder.pid
    finally:
        holder.stdin.close()
        holder.wait()


def test_a_second_process_on_a_run_directory_is_refused_naming_the_holder(tmp_path):
    split, model, config = make_split(8), tiny_model(), make_config(epochs=1)
    run = tmp_path / "run"
    run.mkdir()
    with held(run) as pid:
        with pytest.raises(UserError, match=rf"run: run directory in use by process {pid} on .*since"):
            fit(config, run, model, split, progress=False)
        assert not (run / rundir.LOG).exists()
    assert not (run / ".lock").exists()  # released with its holder
    # a lock file left by a killed process is stale: taken over, and removed when done
    (run / ".lock").write_text(json.dumps({"pid": dead_pid(), "host": "here", "command": "rsmp train",
                                           "since": 0}) + "\n")
    assert fit(config, run, model, split, progress=False)["step"] == 2
    assert not (run / ".lock").exists()


def test_eval_is_refused_while_another_process_holds_the_run(tmp_path, capsys):
    from rsmp_jax.cli import main

    run = tmp_path / "run"
    assert main(["train", "--config", "experiments/smoke.py:no_prediction", "--run-dir", str(run)]) == 0
    with held(run) as pid:
        capsys.readouterr()
        assert main(["eval", "--run-dir", str(run)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"in use by process {pid}" in err


def test_a_half_written_last_log_line_is_dropped_on_resume(tmp_path):
    split, model = make_split(12), tiny_model()
    config = make_config(epochs=2, checkpoint_every=2)  # 6 steps, logged every step
    fit(config, tmp_path / "straight", model, split, progress=False)

    for cut in ('{"step": 5, "epo', '{"step": 5, "epoch": 1, "loss": 1.0}'):  # killed mid-line, or before "\n"
        run = tmp_path / f"run{len(cut)}"
        with pytest.raises(Interrupted):
            fit(config, run, model, InterruptingSplit(split, after=4), progress=False)
        with open(run / rundir.LOG, "a") as log:
            log.write(cut)
        fit(config, run, model, split, progress=False)
        lines = (run / rundir.LOG).read_text().splitlines()
        assert [json.loads(line)["step"] for line in lines] == [1, 2, 3, 4, 5, 6]
        strip = lambda log: [{k: v for k, v in r.items() if k not in ("time", "maps_per_s", "first_step_s")}
                             for r in log]
        assert strip(rundir.read_log(run)) == strip(rundir.read_log(tmp_path / "straight"))


def test_temporaries_of_killed_writers_are_removed(tmp_path):
    split, model, config = make_split(8), tiny_model(), make_config(epochs=1)
    run = tmp_path / "run"
    run.mkdir()
    stale, live = run / f".checkpoint.npz.tmp{dead_pid()}", run / f".log.jsonl.tmp{os.getppid()}"
    stale.write_bytes(b"half a checkpoint")
    live.write_bytes(b"being written by a live process")
    fit(config, run, model, split, progress=False)
    assert not stale.exists() and live.exists()


def test_writers_make_a_missing_output_folder(tmp_path):
    """Was: `rsmp nav buildings --out NEW --control I` drove every episode, then lost them all to a
    FileNotFoundError on the first picture written into the missing folder."""
    from rsmp_jax.files import write_bytes, write_text

    write_text(tmp_path / "new" / "deeper" / "a.md", "table")
    write_bytes(tmp_path / "other" / "b.png", b"png")
    assert (tmp_path / "new" / "deeper" / "a.md").read_text() == "table" and (tmp_path / "other" / "b.png").read_bytes() == b"png"


@pytest.mark.parametrize("key, value, expected", [
    ("learning_rate", -1e-3, "a finite number > 0"),
    ("learning_rate", float("nan"), "a finite number > 0"),
    ("learning_rate", float("inf"), "a finite number > 0"),
    ("batch_size", 0, "an int >= 1"),
    ("batch_size", -4, "an int >= 1"),
    ("epochs", 0, "an int >= 1"),
    ("checkpoint_every", 0, "an int >= 1"),
    ("log_every", 0, "an int >= 1"),
    ("eval_batch_size", 0, "an int >= 1"),
    ("seed", -1, "an int >= 0"),
])
def test_config_values_out_of_range_are_refused(key, value, expected):
    with pytest.raises(UserError, match=rf"x.py: config key 'train.{key}' must be {expected}, got {value}"):
        _check({key: value})


def _check(train: dict) -> None:
    from rsmp_jax.train.config import check_config

    config = make_config()
    config["train"].update(train)
    check_config(config, "x.py")


def test_map_shape_must_be_three_positive_ints():
    from rsmp_jax.train.config import check_config

    for shape in ([64, 64], [64, 0, 27], [64, 64.0, 27]):
        config = make_config()
        config["data"]["map_shape"] = shape
        with pytest.raises(UserError, match=r"'data.map_shape' must be \[height, width, classes\] of ints >= 1"):
            check_config(config, "x.py")


def test_a_checkpoint_of_another_config_of_the_same_model_is_refused(tmp_path, monkeypatch):
    split, model = make_split(8), tiny_model()
    monkeypatch.setattr("rsmp_jax.train.loop.build_model", lambda config: model)
    fit(make_config(epochs=1), tmp_path / "one", model, split, progress=False)
    other = make_config(epochs=1, learning_rate=3e-2)
    rundir.claim(tmp_path / "two", other)
    (tmp_path / "two" / rundir.CHECKPOINT).write_bytes((tmp_path / "one" / rundir.CHECKPOINT).read_bytes())
    with pytest.raises(UserError, match=r"two/checkpoint.npz: checkpoint trained under another config"):
        fit(other, tmp_path / "two", model, split, progress=False)
    with pytest.raises(UserError, match="trained under another config"):
        load_trained(tmp_path / "two")  # what `rsmp eval` and `rsmp predict` load
    assert read_state(tmp_path / "one", model, split)[1]["config_sha256"]


def test_nan_before_the_first_checkpoint_names_no_checkpoint(tmp_path):
    split, model = make_split(8), tiny_model()
    poisoned = ArraySplit(split.maps.copy(), split.labels, split.observed)
    poisoned.maps[:, 0, 0, 0] = np.nan
    with pytest.raises(UserError, match=r"is nan at step 1 .*training stopped, no checkpoint was written$"):
        fit(make_config(epochs=1), tmp_path / "run", model, poisoned, progress=False)
    assert not (tmp_path / "run" / rundir.CHECKPOINT).exists()


def test_a_second_build_on_a_dataset_folder_is_refused_naming_the_holder(tmp_path):
    from rsmp_jax.data.build import build_dataset
    from rsmp_jax.data.plan import load_protocol

    out = tmp_path / "maps"
    out.mkdir()
    with held(out) as pid:
        with pytest.raises(UserError, match=rf"maps: dataset folder in use by process {pid}"):
            build_dataset(load_protocol("smoke"), out)
        assert sorted(p.name for p in out.iterdir()) == [".lock"]  # nothing written


def test_two_frames_with_one_stamp_are_refused_not_merged(tmp_path, capsys):
    """Was: one of the two frames dropped silently (`rsmp accumulate` reported 2 steps for 3 frames)."""
    import dataclasses

    from test_mapping_recording import small_episode

    from rsmp_jax.cli import main
    from rsmp_jax.data.mcap_io import write_episode

    episode = dataclasses.replace(small_episode(), stamps=np.array([0, 500_000_000, 500_000_000]))
    write_episode(str(tmp_path / "rec.mcap"), episode)
    assert main(["accumulate", str(tmp_path / "rec.mcap"), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "rec.mcap: topic /camera/camera_info: two messages with header stamp 500000000 ns" in err
    assert not (tmp_path / "out" / "maps.npz").exists()


def test_episode_files_get_the_usual_file_mode(tmp_path):
    from test_mapping_recording import small_episode

    from rsmp_jax.data.mcap_io import write_episode

    umask = os.umask(0o022)
    try:
        write_episode(str(tmp_path / "rec.mcap"), small_episode())
    finally:
        os.umask(umask)
    assert (tmp_path / "rec.mcap").stat().st_mode & 0o777 == 0o644  # was 0600 (tempfile.mkstemp)
    assert [p.name for p in tmp_path.iterdir()] == ["rec.mcap"]


def test_an_outlier_pose_is_refused_before_the_canvas_is_allocated(tmp_path, capsys):
    """Was: one pose 1 km off grew the canvas to 20,096 cells a side (a 43 GB request)."""
    import dataclasses

    from test_mapping_recording import small_episode

    from rsmp_jax.cli import main
    from rsmp_jax.data.mcap_io import write_episode
    from rsmp_jax.mapping import MapConfig
    from rsmp_jax.mapping.episodes import fit_canvas

    episode = small_episode()
    poses = episode.poses.copy()
    poses[1, 0] += 1000.0
    write_episode(str(tmp_path / "rec.mcap"), dataclasses.replace(episode, poses=poses))
    assert main(["accumulate", str(tmp_path / "rec.mcap"), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert ("rec.mcap: step 1 (stamp 500000000 ns): pose (1001.20, 1.00) lies 1000.2 m from the first pose "
            "(1.00, 1.00); the map canvas reaches 47.1 m (max_canvas_size 1024 cells") in err
    assert not (tmp_path / "out").exists()
    # the cap is configurable, and bounds the canvas itself too
    assert fit_canvas(MapConfig(max_canvas_size=20096), poses).canvas_size == 20096
    with pytest.raises(UserError, match="lies 47.1 m .* reaches 47.1 m"):
        fit_canvas(MapConfig(), np.array([[0.0, 0, 0], [0, 47.11, 0]]))
    assert fit_canvas(MapConfig(), np.array([[0.0, 0, 0], [0, 47.09, 0]])).canvas_size == 1024
    with pytest.raises(ValueError, match="canvas_size 2048 exceeds max_canvas_size 1024"):
        MapConfig(canvas_size=2048)


def test_a_checkpoint_damaged_anywhere_is_refused_in_one_line(tmp_path):
    """Was: 40 flipped bytes inside an array's .npy header escaped as tokenize.TokenError."""
    from rsmp_jax.train.checkpoint import load_checkpoint, save_checkpoint

    # members bigger than zipfile's first read: numpy parses a damaged header before any CRC check
    tree_ = {"params": {"w": np.arange(4096.0).reshape(64, 64), "b": np.zeros(4, np.float32)}, "step": np.int32(3)}
    path, damaged = tmp_path / "ckpt.npz", tmp_path / "damaged.npz"
    save_checkpoint(path, tree_, {"step": 3})
    data = path.read_bytes()
    for start in range(0, 1024, 8):
        damaged.write_bytes(data[:start] + bytes(b ^ 0xFF for b in data[start:start + 40]) + data[start + 40:])
        with pytest.raises(UserError, match="damaged.npz: (truncated or corrupted checkpoint|checksum mismatch)"):
            load_checkpoint(damaged, tree_)


# ---------------------------------------------------------------- command level (phase 2)
def one_line_error(capsys, argv, code=2) -> str:
    from rsmp_jax.cli import main

    capsys.readouterr()
    assert main([str(a) for a in argv]) == code
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    return err


def test_blocked_outputs_are_refused_before_any_work(tmp_path, capsys, monkeypatch):
    """Was: FileExistsError / IsADirectoryError tracebacks, predict and eval only after computing."""
    from test_mapping_recording import small_episode

    from rsmp_jax.data.mcap_io import write_episode
    from rsmp_jax.eval import predict

    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    write_episode(str(tmp_path / "rec.mcap"), small_episode())
    assert "--out" in one_line_error(capsys, ["accumulate", tmp_path / "rec.mcap", "--out", blocker])
    assert "exists and is not a folder" in one_line_error(
        capsys, ["build-dataset", "--protocol", "smoke", "--out", blocker])
    assert "--run-dir" in one_line_error(
        capsys, ["train", "--config", "experiments/smoke.py:no_prediction", "--run-dir", blocker])
    monkeypatch.setattr(predict, "load_model", lambda source: pytest.fail("computed before checking --out"))
    assert "a-file is a file, not a folder" in one_line_error(
        capsys, ["predict", "--run-dir", tmp_path, tmp_path / "rec.mcap", "--out", blocker / "p.png"])
    from rsmp_jax.cli import main

    run = tmp_path / "run"
    assert main(["train", "--config", "experiments/smoke.py:no_prediction", "--run-dir", str(run)]) == 0
    (run / "metrics-test.json").mkdir()
    assert "metrics-test.json: is a folder" in one_line_error(capsys, ["eval", "--run-dir", run])


def test_a_full_disk_is_one_line(tmp_path, capsys, monkeypatch):
    import errno

    from test_mapping_recording import small_episode

    from rsmp_jax.data import recording
    from rsmp_jax.data.mcap_io import write_episode

    def full(path, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    write_episode(str(tmp_path / "rec.mcap"), small_episode())
    monkeypatch.setattr(recording, "write_npz", full)
    err = one_line_error(capsys, ["accumulate", tmp_path / "rec.mcap", "--out", tmp_path / "out"], code=1)
    assert "maps.npz: cannot write it, the disk is full; free some space and run the same command again" in err


def test_bad_arguments_and_inputs_of_eval_and_predict(tmp_path, capsys):
    """Was: --batch-size 0 used the default, --start -5 drew other maps, labels 40 a traceback."""
    from rsmp_jax.cli import main

    run = tmp_path / "run"
    assert main(["train", "--config", "experiments/smoke.py:no_prediction", "--run-dir", str(run)]) == 0
    assert "--batch-size must be >= 1, got 0" in one_line_error(capsys, ["eval", "--run-dir", run, "--batch-size", 0])
    rng = np.random.default_rng(0)
    maps = rng.dirichlet(np.ones(27), (3, 64, 64)).astype(np.float32)
    np.savez(tmp_path / "maps.npz", map=maps, labels=np.full((3, 64, 64), 40, np.uint8))
    for flags in (["--count", -3], ["--count", 0], ["--start", -5]):
        assert "--start must be >= 0 and --count >= 1" in one_line_error(
            capsys, ["predict", "--run-dir", run, tmp_path / "maps.npz", *flags])
    assert "maps.npz: 'labels' holds [40], outside 0..26" in one_line_error(
        capsys, ["predict", "--run-dir", run, tmp_path / "maps.npz"])
    assert not (run / "predictions").exists()
    np.savez(tmp_path / "good.npz", map=maps)
    assert main(["predict", "--run-dir", str(run), str(tmp_path / "good.npz"), "--count", "1"]) == 0
    assert sorted(p.name for p in (run / "predictions").iterdir()) == ["good.npz", "good.png"]  # was: a .tmp PNG left beside it


def test_train_refuses_a_dataset_folder_and_build_a_run_directory(tmp_path, capsys):
    from rsmp_jax.cli import main

    data = tmp_path / "data"
    data.mkdir()
    (data / "manifest.json").write_text("{}")
    assert "is a dataset folder (it holds manifest.json)" in one_line_error(
        capsys, ["train", "--config", "experiments/smoke.py:no_prediction", "--run-dir", data])
    assert not (data / "config.json").exists()
    run = tmp_path / "run"
    assert main(["train", "--config", "experiments/smoke.py:no_prediction", "--run-dir", str(run)]) == 0
    assert "is a run directory (it holds config.json)" in one_line_error(
        capsys, ["build-dataset", "--protocol", "smoke", "--out", run])


def test_a_config_file_with_a_syntax_error_is_one_line(tmp_path, capsys):
    (tmp_path / "bad.py").write_text("def get_config(arg=None):\n    return {)\n")
    assert "bad.py:2: not valid Python" in one_line_error(
        capsys, ["train", "--config", tmp_path / "bad.py", "--run-dir", tmp_path / "run"])


def test_nav_refuses_other_configs_typos_and_corrupt_heads(tmp_path, capsys):
    """Was: KeyError 'weights' for a map-prediction config, typo'd keys ignored, corrupt heads a traceback."""
    from rsmp_jax.configs import load_config
    from rsmp_jax.nav.config import check_config
    from rsmp_jax.nav.experiment import load_heads

    assert "a map-prediction config" in one_line_error(
        capsys, ["nav", "run", "--config", "experiments/smoke.py:m5", "--work", tmp_path, "--out", tmp_path / "o"])
    cfg = load_config("experiments/nav.py:smoke")
    check_config(cfg, "nav.py")
    with pytest.raises(UserError, match="nav.py: unknown nav config key 'control.sped'"):
        check_config({**cfg, "control": {**{k: v for k, v in cfg["control"].items() if k != "speed"}, "sped": 1}},
                     "nav.py")
    with pytest.raises(UserError, match="nav.py: nav config misses key 'seed'"):
        check_config({k: v for k, v in cfg.items() if k != "seed"}, "nav.py")
    (tmp_path / "heads.npz").write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(UserError, match="heads.npz: corrupt heads file"):
        load_heads(str(tmp_path), None, "layout")
    np.savez(tmp_path / "heads.npz", meta=np.array("{}"), **{"prm/dense/w": np.zeros(2)})
    with pytest.raises(UserError, match=r"heads.npz: holds the heads \['prm'\], expected"):
        load_heads(str(tmp_path), None, "layout")


def simulate(out, episodes, steps=2, split="val"):
    return ["simulate", "--split", split, "--episodes", episodes, "--episodes-per-scene", 2, "--steps", steps,
            "--size", 16, "--out", out]


def test_simulate_refuses_to_mix_settings_in_a_folder(tmp_path, capsys):
    """Was: "3 episodes (2 already there)" with 2-step and 3-step episodes mixed."""
    from rsmp_jax.cli import main

    out = tmp_path / "episodes"
    assert main([str(a) for a in simulate(out, 2)]) == 0
    assert "val episodes were simulated with other settings (sim.steps: 2 there, 3 now)" in one_line_error(
        capsys, simulate(out, 3, steps=3))
    assert sorted(p.name for p in out.glob("*.mcap")) == ["val_000000.mcap", "val_000001.mcap"]
    assert main([str(a) for a in simulate(out, 3)]) == 0  # the same settings resume
    assert main([str(a) for a in simulate(out, 1, split="test")]) == 0  # another split has its own
    # a folder from before simulate.json: its first episode is compared
    (out / "simulate.json").unlink()
    assert "2 steps of 16x16 images, but this run makes 4 steps" in one_line_error(capsys, simulate(out, 3, steps=4))


def test_build_from_a_source_folder_checks_contents_and_splits(tmp_path, capsys):
    """Was: a resumed build kept the shards of deleted episodes and missed new ones; a val scene
    named train_* went into train; a file without a scene seed was a traceback; a corrupt
    build.json a traceback."""
    import shutil

    from test_fault_injection import PROTOCOLS

    from rsmp_jax.cli import main

    (tmp_path / "protocols.py").write_text(PROTOCOLS)
    source = tmp_path / "episodes"
    assert main([str(a) for a in simulate(source, 3)]) == 0
    build = lambda out: [str(a) for a in ["build-dataset", "--protocol", "fi", "--protocols", tmp_path / "protocols.py",
                                          "--out", out, "--source", source]]
    assert main(build(tmp_path / "resumed")) == 0
    assert main([str(a) for a in simulate(source, 4)]) == 0  # a new episode
    (source / "val_000000.mcap").unlink()  # and a deleted one
    assert main(build(tmp_path / "resumed")) == 0
    assert main(build(tmp_path / "fresh")) == 0
    resumed, fresh = (json.loads((tmp_path / d / "manifest.json").read_text()) for d in ("resumed", "fresh"))
    assert resumed["splits"] == fresh["splits"] and resumed["splits"]["val"]["num_episodes"] == 3
    assert sorted(p.name for p in (tmp_path / "resumed" / "val").iterdir()) == \
        sorted(p.name for p in (tmp_path / "fresh" / "val").iterdir())
    # a val scene filed as train
    misfiled = tmp_path / "misfiled"
    misfiled.mkdir()
    shutil.copy(source / "val_000001.mcap", misfiled / "train_000000.mcap")
    source = misfiled
    assert "train_000000.mcap: filed as train, but its scene seed" in one_line_error(capsys, build(tmp_path / "m"))
    # a recording without a scene seed
    from test_mapping_recording import small_episode

    from rsmp_jax.data.mcap_io import write_episode

    (misfiled / "train_000000.mcap").unlink()
    write_episode(str(misfiled / "val_000000.mcap"), small_episode())
    assert "val_000000.mcap: records no scene seed" in one_line_error(capsys, build(tmp_path / "n"))
    # a corrupt build.json
    (tmp_path / "fresh" / "build.json").write_text("{broken")
    source = tmp_path / "episodes"
    assert "build.json: not valid JSON" in one_line_error(capsys, build(tmp_path / "fresh"))


@pytest.mark.parametrize("change, message", [
    ({"mapping": {"map_sise": 32}}, "'mapping': MapConfig.__init__() got an unexpected keyword argument 'map_sise'"),
    ({"mapping": {"resolution": -0.1}}, "'mapping': MapConfig: map_size, canvas_size >= 2 and resolution > 0"),
    ({"sim": {"stepz": 2}}, "'sim': SimConfig.__init__() got an unexpected keyword argument 'stepz'"),
    ({"maps": {"train": -1, "val": 1, "test": 1}}, "'maps' must give an int >= 0 for each of train, val, test"),
    ({"sampling": "all"}, "'sampling' must be one of end, last, step, got 'all'"),
    ({"episodes_per_shard": 0}, "'episodes_per_shard' must be an int >= 1, got 0"),
])
def test_protocol_sections_are_checked_when_loaded(tmp_path, capsys, change, message):
    """Was: TypeError / ValueError tracebacks from MapConfig(**mapping) and SimConfig(**sim)."""
    (tmp_path / "protocols.py").write_text("from datasets import get_config as base\n\n"
                                           f"def get_config(name):\n    return {{**base('smoke'), **{change!r}}}\n")
    (tmp_path / "datasets.py").write_text(open("experiments/datasets.py").read())
    err = one_line_error(capsys, ["build-dataset", "--protocol", "smoke", "--protocols", tmp_path / "protocols.py",
                                  "--out", tmp_path / "out"])
    assert f"--protocol smoke: {message}" in err
    assert not (tmp_path / "out").exists()


def test_an_edited_config_json_is_refused_in_one_line(tmp_path, capsys):
    """Was: TypeError traceback for a config.json that is a list."""
    from rsmp_jax.cli import main

    run = tmp_path / "run"
    assert main(["train", "--config", "experiments/smoke.py:no_prediction", "--run-dir", str(run)]) == 0
    config = json.loads((run / "config.json").read_text())
    (run / "config.json").write_text("[1, 2]")
    assert "config.json: not a config (a JSON object), got list" in one_line_error(capsys, ["eval", "--run-dir", run])
    config["train"]["batch_size"] = 0
    (run / "config.json").write_text(json.dumps(config))
    assert "config.json: config key 'train.batch_size' must be an int >= 1, got 0" in one_line_error(
        capsys, ["eval", "--run-dir", run])
