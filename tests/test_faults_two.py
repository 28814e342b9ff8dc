"""Faults and bad input, part two (issue 35): outputs that would overwrite an input, failed writes
(read-only, file-size limit, full disk) as one line naming the file, exceptions of config files,
arrays checked before use, options bounded by the memory they imply, diverging runs, failed
starts that blocked the corrected retry, temporaries of killed writers. Each test reproduces a
defect of the code before the fix."""

import contextlib
import dataclasses
import errno
import json
import os
import resource
import subprocess

import numpy as np
import pytest
from test_faults import dead_pid
from test_train import make_config, make_split, read_state, tiny_model

from rsmp_jax import checks, files
from rsmp_jax.cli import main
from rsmp_jax.errors import OutOfSpace, UserError
from rsmp_jax.train import rundir
from rsmp_jax.train.loop import fit


def one_line(capsys, argv, code=2) -> str:
    """`rsmp ARGV` exits `code` with one `rsmp: error:` line on stderr; -> that line."""
    capsys.readouterr()
    assert main([str(a) for a in argv]) == code
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("rsmp: error: "), err
    return err


@contextlib.contextmanager
def read_only(folder):
    """`folder` refusing new files for the block, also to root (chattr +i); skips where neither works."""
    folder.mkdir(parents=True, exist_ok=True)
    os.chmod(folder, 0o555)
    immutable = False
    try:
        with contextlib.suppress(OSError):
            (folder / ".probe").touch()
            (folder / ".probe").unlink()
            immutable = subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode == 0
            if not immutable:
                pytest.skip("cannot make a read-only folder here (root without chattr)")
        yield folder
    finally:
        if immutable:
            subprocess.run(["chattr", "-i", str(folder)], check=True)
        os.chmod(folder, 0o755)


# ---- outputs: never an input; read-only, file-size limit, full disk: one line naming the file

def test_predict_refuses_an_output_that_would_overwrite_its_input(tmp_path, capsys):
    shard = tmp_path / "shard-00000.npz"
    np.savez(shard, map=np.full((1, 4, 4, 27), 1 / 27, np.float32))
    before = shard.read_bytes()
    err = one_line(capsys, ["predict", "--run-dir", tmp_path / "run", shard, "--out", tmp_path / "shard-00000.png"])
    assert "is the input" in err and str(shard) in err
    assert shard.read_bytes() == before


def test_preview_topology_and_summary_refuse_to_overwrite_their_input(tmp_path, capsys):
    episode = tmp_path / "ep.mcap"
    episode.write_bytes(b"an episode")
    assert "is the input" in one_line(capsys, ["preview", episode, "--out", episode])
    assert episode.read_bytes() == b"an episode"
    topology = tmp_path / "topology.json"
    assert main(["nav", "topology", "--config", "experiments/nav.py:smoke", "--out", str(topology)]) == 0
    before = topology.read_bytes()
    assert "is the input" in one_line(capsys, ["nav", "topology", "--config", "experiments/nav.py:smoke",
                                               "--topology", topology, "--out", topology])
    assert topology.read_bytes() == before
    readme = tmp_path / "README.md"
    readme.write_text("# a readme\n")
    assert "is the input" in one_line(capsys, ["summary", "--runs", tmp_path, "--out", readme, "--readme", readme])
    assert readme.read_text() == "# a readme\n"


def test_topology_into_a_read_only_folder_is_one_line(tmp_path, capsys):
    with read_only(tmp_path / "ro") as folder:
        err = one_line(capsys, ["nav", "topology", "--config", "experiments/nav.py:smoke", "--out", folder / "t.json"])
    assert "not writable" in err and "t.json" in err


def test_a_file_size_limit_is_one_line_naming_the_file(tmp_path):
    split, model = make_split(4), tiny_model()
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (8 << 10, hard))  # Python ignores SIGXFSZ: writes get EFBIG
    try:
        with pytest.raises(OutOfSpace, match=r"big.npz: cannot write it, larger than this process's file-size limit"):
            files.write_npz(tmp_path / "big.npz", {"a": np.zeros(1 << 16)})
        with pytest.raises(OutOfSpace, match=r"run/checkpoint.npz: cannot write it, larger than"):
            fit(make_config(epochs=1), tmp_path / "run", model, split, progress=False)
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
    assert sorted(os.listdir(tmp_path)) == ["run"]  # no temporary left
    assert fit(make_config(epochs=1), tmp_path / "run", model, split, progress=False)["step"] == 1  # it resumes


def test_a_full_disk_during_an_append_names_the_file(tmp_path, capsys, monkeypatch):
    # a write to an open stream raises an OSError without a file name: the line named "a file"
    with pytest.raises(OutOfSpace, match=r"log.jsonl: cannot write it, the disk is full"):
        with files.writing(tmp_path / "log.jsonl"):
            raise OSError(errno.ENOSPC, "No space left on device")

    def full(self, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("pathlib.Path.write_text", full)
    err = one_line(capsys, ["nav", "topology", "--config", "experiments/nav.py:smoke", "--out", tmp_path / "t.json"],
                   code=1)
    assert "t.json: cannot write it, the disk is full" in err


# ---- config files: any exception is one line naming the file

@pytest.mark.parametrize("body, raised", [
    ("import no_such_module_here\ndef get_config(arg=None):\n    return {}\n", "ModuleNotFoundError"),
    ("def get_config(arg=None):\n    return 1 / 0\n", "ZeroDivisionError"),
    ("def get_config(arg=None):\n    return undefined_name\n", "NameError"),
])
def test_an_exception_in_a_config_file_is_one_line(tmp_path, capsys, body, raised):
    config = tmp_path / "config.py"
    config.write_text(body)
    err = one_line(capsys, ["train", "--config", config, "--run-dir", tmp_path / "run"])
    assert str(config) in err and raised in err
    assert not (tmp_path / "run").exists()


# ---- arrays checked before use

@pytest.mark.parametrize("edit, message", [
    (lambda m: -m, "below 0"),
    (lambda m: 2 * m, "sums to 2"),
    (lambda m: 0.5 * m, "sums to 0.5"),
    (lambda m: np.where(m > 0.2, np.nan, m), "non-finite"),
    (lambda m: (m * 100).astype(np.int64), "dtype int64"),
])
def test_predict_refuses_maps_that_are_no_probabilities(tmp_path, edit, message):
    from rsmp_jax.eval.figures import read_maps

    maps = np.random.default_rng(0).dirichlet(np.ones(27), (2, 4, 4)).astype(np.float32)
    np.savez(tmp_path / "m.npz", map=edit(maps))
    with pytest.raises(UserError, match=message):
        read_maps(tmp_path / "m.npz")
    np.savez(tmp_path / "ok.npz", map=maps.astype(np.float16))  # float16 rounding is no error
    assert read_maps(tmp_path / "ok.npz")["map"].shape == (2, 4, 4, 27)


def test_inputs_of_the_wrong_kind_are_named(tmp_path, capsys):
    from rsmp_jax.eval.figures import read_maps

    png = tmp_path / "panel.png"
    files.write_image(png, np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(UserError, match="panel.png: not an .npz file \\(it is a PNG image\\)"):
        read_maps(png)
    assert "is a folder" in one_line(capsys, ["accumulate", tmp_path, "--out", tmp_path / "acc"])


@pytest.mark.parametrize("edit, message", [
    (lambda spec: spec["doors"][0].update(along_m="far"), "along_m must be a finite number"),
    (lambda spec: spec["doors"][0].update(along_m=float("nan")), "along_m must be a finite number"),
    (lambda spec: spec["doors"][0].update(room=["R1A"]), "room must be a name"),
    (lambda spec: spec.update(regions="R1A"), "regions must be a list"),
    (lambda spec: spec.update(doors={"room": "R1A"}), "doors must be a list of objects"),
])
def test_topology_values_of_the_wrong_type_are_one_line(tmp_path, edit, message):
    from rsmp_jax.nav import building, topology

    spec = topology.building_spec(building.make_building(_nav_config()["building"]))
    edit(spec)
    path = tmp_path / "topology.json"
    path.write_text(json.dumps(spec))
    with pytest.raises(UserError, match=message):
        topology.load_topology(str(path))


def _nav_config() -> dict:
    from rsmp_jax.configs import load_config

    return load_config("experiments/nav.py:smoke")


def test_a_truncated_nav_feature_cache_is_one_line(tmp_path):
    from rsmp_jax.nav.collect import load_dataset

    path = tmp_path / "dataset.npz"
    files.write_npz(path, {"meta": np.array("{}"), "x": np.zeros((64, 64), np.float32)})
    path.write_bytes(path.read_bytes()[:300])
    with pytest.raises(UserError, match="dataset.npz: not a nav feature cache"):
        load_dataset(str(path))


def test_mpcat40_is_refused_on_a_recording_of_our_simulator(tmp_path):
    from test_mapping_recording import small_episode

    from rsmp_jax.data.mcap_io import write_episode
    from rsmp_jax.data.recording import recording_maps

    path = tmp_path / "ours.mcap"
    write_episode(str(path), dataclasses.replace(small_episode(), scene_seed=7))
    with pytest.raises(UserError, match="scene seed 7 .*leave out --mpcat40"):
        recording_maps(path, {}, mpcat40=True)


# ---- counts, sizes and batches bounded by the memory they imply

def test_options_that_cannot_fit_in_memory_are_refused_before_allocating(tmp_path, capsys, monkeypatch):
    from rsmp_jax.eval.evaluator import Evaluator
    from rsmp_jax.models import build_model
    from rsmp_jax.train.loop import check_train_state_memory
    from rsmp_jax.train.optim import adam

    err = one_line(capsys, ["simulate", "--split", "val", "--episodes", 1, "--size", 100000, "--out", tmp_path / "s"])
    assert "--size 100000" in err and "GiB" in err and not (tmp_path / "s").exists()
    with pytest.raises(UserError, match="eval batch size 10000000: needs about .* GiB.*holds 8 maps"):
        Evaluator(make_split(8), tiny_model(), 10 ** 7, where="data/test")
    with pytest.raises(UserError, match="data/test: holds no maps"):
        Evaluator(make_split(0), tiny_model(), 4, where="data/test")
    config = {"name": "x.py:m0", "model": {"name": "l2m_unet", "num_classes": 27, "width": 64}}
    with pytest.raises(UserError, match=r"x.py:m0: model .*width.*64.* parameters\): needs about .* GiB"):
        check_train_state_memory(config, build_model(config["model"]), adam(1e-3), (64, 64, 27))
    monkeypatch.setattr(checks, "available_memory", lambda: 1 << 20)  # 1 MiB: even the tiny model is refused
    monkeypatch.setattr(checks, "device_memory", lambda: None)
    with pytest.raises(UserError, match="more than the 0.0 GiB available"):
        check_train_state_memory({"name": "t", "model": {"name": "tiny"}}, tiny_model(2048), adam(1e-3), (8, 8, 27))


# ---- runs: divergence, failed starts, multi-host options

def test_a_diverging_run_stops_and_keeps_its_last_good_checkpoint(tmp_path):
    split, model = make_split(12), tiny_model()
    config = make_config(learning_rate=1e6, epochs=3, checkpoint_every=1, log_every=1)
    with pytest.raises(UserError, match=r"the loss diverged .* at step 2 .*last good checkpoint kept.*step 1"):
        fit(config, tmp_path / "run", model, split, progress=False)
    assert read_state(tmp_path / "run", model, split)[1]["step"] == 1


def test_a_failed_start_does_not_block_the_corrected_config(tmp_path):
    split, model = make_split(12), tiny_model()
    with pytest.raises(UserError, match="fewer than one batch"):
        fit(make_config(batch_size=16), tmp_path / "run", model, split, progress=False)
    assert fit(make_config(batch_size=4, epochs=1), tmp_path / "run", model, split, progress=False)["step"] == 3
    with pytest.raises(UserError, match="run directory of a different config .*checkpoint.npz"):  # now it is bound
        rundir.claim(tmp_path / "run", make_config(batch_size=2))


def test_a_failed_build_start_does_not_block_the_corrected_build(tmp_path, capsys):
    from test_fault_injection import PROTOCOLS

    (tmp_path / "protocols.py").write_text(PROTOCOLS.replace('"train": 8, "val": 2, "test": 2', '"train": 1, "val": 0, "test": 0'))
    build = ["build-dataset", "--protocol", "fi", "--protocols", tmp_path / "protocols.py", "--out", tmp_path / "maps"]
    (tmp_path / "empty").mkdir()
    one_line(capsys, [*build, "--source", tmp_path / "empty"])
    split = tmp_path / "maps" / "train"
    split.mkdir(parents=True, exist_ok=True)
    stale = split / f".shard-00000.npz.tmp{dead_pid()}"
    stale.write_bytes(b"half a shard")
    assert main([str(a) for a in build]) == 0
    assert (tmp_path / "maps" / "manifest.json").is_file() and not stale.exists()


def test_a_failed_simulate_start_binds_nothing_and_stale_episodes_are_removed(tmp_path):
    from rsmp_jax.data.simulated import claim_settings, simulate_split
    from rsmp_jax.sim.render import Camera
    from rsmp_jax.sim.simulate import SimConfig

    out = tmp_path / "episodes"
    out.mkdir()
    claim_settings(out, "val", 2, SimConfig(camera=Camera(width=99999, height=99999)))  # then the start failed
    stale = out / f".val_000000.mcap.tmp{dead_pid()}"
    stale.write_bytes(b"half an episode")
    assert simulate_split("val", 0, out, 2, SimConfig(camera=Camera(width=16, height=16))) == (0, 0)
    assert not stale.exists()
    assert json.loads((out / "simulate.json").read_text())["val"]["sim"]["camera"]["width"] == 16


@pytest.mark.parametrize("argv, message", [
    (["--num-processes", 2], "missing --coordinator, --process-id"),
    (["--coordinator", "h:1", "--num-processes", 2, "--process-id", 2], "--process-id in 0..1"),
])
def test_multi_host_options_go_together(tmp_path, capsys, argv, message):
    err = one_line(capsys, ["train", "--config", "experiments/smoke.py:no_prediction", "--run-dir", tmp_path / "r", *argv])
    assert message in err and not (tmp_path / "r").exists()
