"""Fault injection: `rsmp build-dataset` and `rsmp train` killed with SIGKILL at seeded random
points (after k shards / log records, plus a random delay: mid-shard, mid-checkpoint, mid-report),
run again until they finish, end with exactly the files of an uninterrupted run.

Kept small for CI: a 6-shard dataset of 32 x 32 maps (2-step episodes), and `rsmp train` with the
tiny model of test_train.py put in the model registry by a wrapper (the CLI, config loading, data
loader, checkpoints and log are the real ones). Compilations are shared through a persistent
cache, so a restart costs about the imports.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

TESTS = Path(__file__).resolve().parent

PROTOCOLS = """
def get_config(name):
    return {"name": name, "maps": {"train": 8, "val": 2, "test": 2}, "sim": {"steps": 2},
            "mapping": {"map_size": 32, "canvas_size": 96}, "sampling": "step", "episodes_per_scene": 2,
            "episodes_per_shard": 1}
"""

CONFIG = """
def get_config(arg=None):
    return {{"name": "fault-injection", "protocol": "fi", "variant": "tiny", "model": {{"name": "tiny"}},
            "data": {{"root": {root!r}, "map_shape": [32, 32, 27], "train_split": "train", "eval_split": "test"}},
            "train": {{"batch_size": 2, "epochs": 150, "learning_rate": 1e-2, "seed": 0,
                      "checkpoint_every": 3, "log_every": 1, "eval_batch_size": 2}}}}
"""

RSMP = f"""
import sys
sys.path.insert(0, {str(TESTS)!r})
from test_train import tiny_model
from rsmp_jax.models import registry
registry.VARIANTS["tiny"] = registry.Variant(lambda config: tiny_model(), {{}})
from rsmp_jax.cli import main
sys.exit(main(sys.argv[1:]))
"""


def rsmp(args, env, kill_when=None, delay_s=0.0):
    """Run `rsmp ARGS` (the wrapper); with kill_when (a () -> bool), SIGKILL it `delay_s` after
    kill_when() first holds. -> the return code (-9 if killed)."""
    process = subprocess.Popen([sys.executable, "-c", RSMP, *args], env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True)
    if kill_when is not None:
        while process.poll() is None and not kill_when():
            time.sleep(0.002)
        time.sleep(delay_s)
        if process.poll() is None:
            process.send_signal(signal.SIGKILL)
    _, err = process.communicate(timeout=300)
    assert process.returncode in (0, -signal.SIGKILL), err
    return process.returncode


def tree(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    root = tmp_path_factory.mktemp("fault-injection")
    (root / "protocols.py").write_text(PROTOCOLS)
    return root, {**os.environ, "JAX_PLATFORMS": "cpu", "JAX_COMPILATION_CACHE_DIR": str(root / "jax-cache"),
                  "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0", "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0"}


def build_args(root, out):
    return ["build-dataset", "--protocol", "fi", "--protocols", str(root / "protocols.py"), "--out", str(out)]


@pytest.mark.slow
def test_killed_build_dataset_finishes_equal_to_an_uninterrupted_one(env):
    root, environ = env
    assert rsmp(build_args(root, root / "straight"), environ) == 0
    expected = tree(root / "straight")
    assert len([name for name in expected if name.endswith(".npz")]) == 6
    rng = np.random.default_rng(9)
    out, kills = root / "killed", 0
    for shards in sorted(rng.integers(0, 6, 3)):  # kill after 0..5 finished shards, + 0-0.4 s
        done = lambda: len(list(out.glob("*/shard-*.json"))) >= shards
        kills += rsmp(build_args(root, out), environ, kill_when=done, delay_s=rng.uniform(0, 0.4)) != 0
    assert kills >= 2  # the kills landed while it ran
    assert rsmp(build_args(root, out), environ) == 0
    got = tree(out)
    assert sorted(got) == sorted(expected)  # no lock, no temporaries left
    assert [name for name in got if got[name] != expected[name]] == []


def _log(run):
    return [{k: v for k, v in json.loads(line).items() if k not in ("time", "maps_per_s", "first_step_s")}
            for line in (run / "log.jsonl").read_text().splitlines()]


@pytest.mark.slow
def test_killed_train_finishes_equal_to_an_uninterrupted_one(env):
    root, environ = env
    data = root / "straight"
    if not (data / "manifest.json").is_file():
        assert rsmp(build_args(root, data), environ) == 0
    (root / "train.py").write_text(CONFIG.format(root=str(data)))
    train = lambda run: ["train", "--config", str(root / "train.py"), "--run-dir", str(root / run), "--no-progress"]
    assert rsmp(train("straight-run"), environ) == 0
    expected = tree(root / "straight-run")
    assert len(_log(root / "straight-run")) == 600
    rng = np.random.default_rng(4)
    log, kills = root / "killed-run" / "log.jsonl", 0
    for records in sorted(rng.integers(1, 300, 3)):  # kill after k log records (of 600), + 0-20 ms
        logged = lambda: log.is_file() and log.read_bytes().count(b"\n") >= records
        kills += rsmp(train("killed-run"), environ, kill_when=logged, delay_s=rng.uniform(0, 0.02)) != 0
    assert kills >= 2
    assert rsmp(train("killed-run"), environ) == 0
    got = tree(root / "killed-run")
    assert sorted(got) == sorted(expected)
    assert got["checkpoint.npz"] == expected["checkpoint.npz"] and got["config.json"] == expected["config.json"]
    assert _log(root / "killed-run") == _log(root / "straight-run")
