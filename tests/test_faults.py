"""Faults and bad input (issue 9): run-directory locks, half-written logs, leftover temporaries,
config values out of range, checkpoints of another config, duplicate stamps, outlier poses.
Each test reproduces a defect of the code before the fix."""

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


def test_a_second_process_on_a_run_directory_is_refused_naming_the_holder(tmp_path):
    split, model, config = make_split(8), tiny_model(), make_config(epochs=1)
    run = tmp_path / "run"
    run.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(run)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "holding\n"
        with pytest.raises(UserError, match=rf"run: run directory in use by process {holder.pid} on .*since"):
            fit(config, run, model, split, progress=False)
        assert not (run / rundir.LOG).exists()
    finally:
        holder.stdin.close()
        holder.wait()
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
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(run)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "holding\n"
        capsys.readouterr()
        assert main(["eval", "--run-dir", str(run)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"in use by process {holder.pid}" in err
    finally:
        holder.stdin.close()
        holder.wait()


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
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "holding\n"
        with pytest.raises(UserError, match=rf"maps: dataset folder in use by process {holder.pid}"):
            build_dataset(load_protocol("smoke"), out)
        assert sorted(p.name for p in out.iterdir()) == [".lock"]  # nothing written
    finally:
        holder.stdin.close()
        holder.wait()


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
