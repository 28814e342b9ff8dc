"""benchmarks/gpu_check.sh's exit status, with a stub for python (nothing computes): a training stopped by a
signal counts as worked only with a checkpoint that run wrote, never one left by an earlier call."""

import os
import subprocess
import time
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "gpu_check.sh"
STUB = """#!/bin/bash
# python for gpu_check.sh: `train` exits TRAIN_RC, writing its checkpoint when SAVE=1; the rest succeeds
case "$*" in
  *" train "*) [ "$SAVE" = 1 ] && mkdir -p runs/gpu-smoke-m5 && touch runs/gpu-smoke-m5/checkpoint.npz
               exit "$TRAIN_RC" ;;
esac
"""


@pytest.mark.parametrize("train_rc, saves, stale, worked", [
    (0, False, False, True),  # finished, or stopped at its time cap (the train command saves then)
    (124, True, False, True),  # the backstop's SIGINT, checkpoint saved
    (130, True, True, True),
    (130, False, True, False),  # stopped by a signal before it saved: an earlier call's checkpoint is no result
    (130, False, False, False),
    (1, True, False, False),  # training failed
])
def test_a_stopped_training_passes_only_with_its_own_checkpoint(tmp_path, train_rc, saves, stale, worked):
    (tmp_path / "py").write_text(STUB)
    (tmp_path / "py").chmod(0o755)
    if stale:
        (tmp_path / "runs" / "gpu-smoke-m5").mkdir(parents=True)
        (tmp_path / "runs" / "gpu-smoke-m5" / "checkpoint.npz").touch()
        time.sleep(0.05)  # the earlier checkpoint is older than this run's start
    env = {**os.environ, "OUT": "out", "PYTHON": "./py", "TRAIN_RC": str(train_rc), "SAVE": str(int(saves))}
    done = subprocess.run(["bash", str(SCRIPT), "smoke", "1"], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert (done.returncode == 0) == worked, done.stdout + done.stderr
    assert ("no checkpoint saved by this run" in done.stdout) == (train_rc == 130 and not saves)
