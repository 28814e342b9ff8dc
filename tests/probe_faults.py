"""Probes of faults and bad input (issue 9), as a new user would try them; counts the outcomes.

    .venv/bin/python tests/probe_faults.py [--only SUBSTRING] [--skip SUBSTRING]

Every probe runs `rsmp ...` in this process (rsmp_jax.cli.main; a few kill a subprocess) on a
tiny workspace in a temporary folder (a 6-shard dataset of 32 x 32 maps, a run of the tiny model
of tests/test_train.py put in the model registry, small MCAP recordings) and is classified as
  clear      bad input refused with exit 2 and one line (argparse's usage errors count too)
  traceback  an exception other than UserError escaped (what a user sees as a traceback)
  silent     bad input accepted: exit 0 where an error was due, or a leftover/mixed state
  loss       a resume or re-run whose result differs from a clean run's
  handled    an oddity handled as documented (a stale lock taken over, a half line dropped)
Prints one line per probe and the counts; exits 0 (it measures, it does not assert).
"""

import argparse
import contextlib
import dataclasses
import io
import itertools
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import traceback
from pathlib import Path

TESTS = Path(__file__).resolve().parent
sys.path.insert(0, str(TESTS))
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np  # noqa: E402
from test_fault_injection import CONFIG, PROTOCOLS, tree  # noqa: E402
from test_faults import held  # noqa: E402
from test_mapping_recording import small_episode  # noqa: E402
from test_train import tiny_model  # noqa: E402

from rsmp_jax import cli  # noqa: E402
from rsmp_jax.data.mcap_io import write_episode  # noqa: E402
from rsmp_jax.models import registry  # noqa: E402

registry.VARIANTS["tiny"] = registry.Variant(lambda config: tiny_model(), {})

HOLDER = """
import fcntl, json, os, sys, time
with open(os.path.join(sys.argv[1], ".lock"), "a+") as f:  # what rsmp_jax.locks holds, taken by hand
    fcntl.flock(f, fcntl.LOCK_EX)
    f.write(json.dumps({"pid": os.getpid(), "host": "probe", "command": "probe", "since": time.time()}) + "\\n")
    f.flush()
    print("holding", flush=True)
    sys.stdin.read()
"""


def rsmp(*argv) -> tuple:
    """-> (exit code or None, stderr text, traceback text or None) of `rsmp ARGV` in this process."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            return cli.main([str(a) for a in argv]), err.getvalue(), None
        except SystemExit as exit_:  # argparse
            return exit_.code, err.getvalue(), None
        except Exception:  # noqa: BLE001 - the probe counts them
            return None, err.getvalue(), traceback.format_exc(limit=-1).strip().splitlines()[-1]


def expect_error(*argv, check=None, code_due=2, want=None) -> tuple:
    """-> (outcome, detail): an error is due (exit `code_due`, one line, containing `want` if given:
    an error for another reason means the fault itself went unnoticed)."""
    code, err, tb = rsmp(*argv)
    if tb:
        return "traceback", tb
    errors = [line for line in err.replace("\r", "\n").splitlines()  # argparse's: "rsmp simulate: error: ..."
              if re.match(r"rsmp( [a-z-]+)?: error: ", line)]
    if code == code_due and len(errors) == 1 and "Traceback" not in err:
        if check is not None and not check():
            return "silent", "refused, but left something behind"
        if want is not None and want not in errors[0]:
            return "silent", f"refused for another reason: {errors[0]}"
        return "clear", errors[0]
    return "silent", f"exit {code}"


class Workspace:
    """The shared fixtures of the probes, made once in `root`."""

    def __init__(self, root: Path):
        self.root = root
        (root / "protocols.py").write_text(PROTOCOLS)
        self.data = root / "maps"
        assert rsmp(*self.build_args(self.data))[0] == 0
        self.config = root / "train.py"
        self.config.write_text(CONFIG.format(root=str(self.data)).replace('"epochs": 150', '"epochs": 2'))
        self.run = root / "run"
        assert rsmp("train", "--config", self.config, "--run-dir", self.run, "--no-progress")[0] == 0
        self.rec = root / "rec.mcap"
        write_episode(str(self.rec), small_episode())

    def build_args(self, out, *extra):
        return ["build-dataset", "--protocol", "fi", "--protocols", self.root / "protocols.py", "--out", out, *extra]

    def fresh(self, name) -> Path:
        path = self.root / "probes" / name
        path.parent.mkdir(exist_ok=True)
        return path

    def copy_run(self, name) -> Path:
        path = self.fresh(name)
        shutil.copytree(self.run, path)
        return path

    def config_with(self, name, edit) -> Path:
        """A copy of the training config with `edit(config_dict_source)` applied to its text."""
        path = self.fresh(name + ".py")
        path.write_text(edit(self.config.read_text()))
        return path

    def recording(self, name, **changes) -> Path:
        path = self.fresh(name + ".mcap")
        write_episode(str(path), dataclasses.replace(small_episode(), **changes))
        return path


def sim(out, episodes=2, steps=2) -> tuple:
    return ("simulate", "--split", "val", "--episodes", episodes, "--episodes-per-scene", 2, "--steps", steps,
            "--size", 16, "--out", out)


def probes(ws: Workspace):
    """(name, function -> (outcome, detail)) for every probe."""
    serial = itertools.count()
    train = lambda config, run: expect_error("train", "--config", config, "--run-dir", ws.fresh(run), "--no-progress")

    # ---- item 7: training config values
    for key, old, new in [("learning_rate", "1e-2", "-1e-3"), ("learning_rate", "1e-2", "0.0"),
                          ("learning_rate", "1e-2", "float('nan')"), ("learning_rate", "1e-2", "float('inf')"),
                          ("batch_size", "2", "0"), ("batch_size", "2", "-2"), ("batch_size", "2", "'2'"),
                          ("epochs", "2", "0"), ("epochs", "2", "-1"), ("checkpoint_every", "3", "0"),
                          ("log_every", "1", "0"), ("eval_batch_size", "2", "0"), ("seed", "0", "-1")]:
        name = f"config-{key}={new}"
        yield name, lambda key=key, old=old, new=new, name=name: train(
            ws.config_with(name, lambda s: s.replace(f'"{key}": {old}', f'"{key}": {new}', 1)), name + "-run")
    yield "config-map_shape=[32,32]", lambda: train(
        ws.config_with("shape2", lambda s: s.replace("[32, 32, 27]", "[32, 32]")), "shape2-run")
    yield "config-unknown-key", lambda: train(
        ws.config_with("lr-key", lambda s: s.replace('"learning_rate"', '"lr"')), "lr-key-run")
    yield "config-missing-file", lambda: train(ws.root / "nope.py", "nope-run")
    yield "config-syntax-error", lambda: train(ws.config_with("syntax", lambda s: s + "\n)("), "syntax-run")

    # ---- items 3, 4, 10: run directories, checkpoints, logs
    def two_trains():
        with held(ws.copy_run("locked-train"), HOLDER) as pid:
            outcome = expect_error("train", "--config", ws.config, "--run-dir", ws.fresh("locked-train"),
                                   "--no-progress", want="in use")
        return outcome if str(pid) in outcome[1] or outcome[0] != "clear" else ("silent", "holder not named")
    yield "lock-second-train", two_trains

    def eval_while_held():
        run = ws.copy_run("locked-eval")
        with held(run, HOLDER):
            return expect_error("eval", "--run-dir", run, want="in use")
    yield "lock-eval-while-train", eval_while_held

    def build_while_held():
        out = ws.fresh("locked-build")
        out.mkdir()
        with held(out, HOLDER):
            return expect_error(*ws.build_args(out), want="in use")
    yield "lock-second-build", build_while_held

    def stale_lock():
        run = ws.copy_run("stale-lock")
        (run / ".lock").write_text('{"pid": 999999, "host": "x", "command": "rsmp train", "since": 0}\n')
        code, err, tb = rsmp("eval", "--run-dir", run)
        return ("handled", "stale lock taken over") if code == 0 and not (run / ".lock").exists() else \
            ("traceback", tb) if tb else ("silent", f"exit {code}: {err.strip()[-80:]}")
    yield "lock-stale", stale_lock

    yield "eval-no-run-dir", lambda: expect_error("eval", "--run-dir", ws.fresh("absent"))

    def corrupt(name, target, damage):
        run = ws.copy_run(name)
        path = run / target
        path.write_bytes(damage(path.read_bytes()))
        return expect_error("eval", "--run-dir", run)
    yield "eval-corrupt-config.json", lambda: corrupt("bad-config", "config.json", lambda b: b[:-20])
    yield "eval-truncated-checkpoint", lambda: corrupt("short-ckpt", "checkpoint.npz", lambda b: b[: len(b) // 2])
    yield "eval-flipped-checkpoint", lambda: corrupt("flip-ckpt", "checkpoint.npz",
                                                    lambda b: b[:300] + bytes(x ^ 0xFF for x in b[300:340]) + b[340:])

    def other_config_checkpoint():
        other = ws.config_with("other-lr", lambda s: s.replace('"learning_rate": 1e-2', '"learning_rate": 3e-2'))
        run = ws.fresh("other-lr-run")
        assert rsmp("train", "--config", other, "--run-dir", run, "--no-progress")[0] == 0
        shutil.copy(ws.run / "checkpoint.npz", run / "checkpoint.npz")
        return expect_error("eval", "--run-dir", run)
    yield "eval-checkpoint-of-another-config", other_config_checkpoint
    yield "train-run-dir-of-another-config", lambda: expect_error(
        "train", "--config", ws.config_with("epochs3", lambda s: s.replace('"epochs": 2', '"epochs": 3')),
        "--run-dir", ws.copy_run("other-config"), "--no-progress")

    def half_written_log():
        run = ws.copy_run("half-line")
        (run / "checkpoint.npz").unlink()  # resume from scratch: the log is truncated to step 0 first
        with open(run / "log.jsonl", "a") as log:
            log.write('{"step": 9, "ep')
        code, err, tb = rsmp("train", "--config", ws.config, "--run-dir", run, "--no-progress")
        if tb or code != 0:
            return ("traceback", tb) if tb else ("silent", err.strip()[-100:])
        same = tree(run)["log.jsonl"].count(b"\n") == tree(ws.run)["log.jsonl"].count(b"\n")
        return ("handled", "half line dropped") if same else ("loss", "log differs")
    yield "log-half-written-line", half_written_log

    def leftover_temporary():
        run = ws.copy_run("tmp-left")
        dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                              text=True).stdout.strip()
        (run / f".checkpoint.npz.tmp{dead}").write_bytes(b"half")
        rsmp("eval", "--run-dir", run)
        return ("silent", "left forever") if (run / f".checkpoint.npz.tmp{dead}").exists() else ("handled", "removed")
    yield "checkpoint-temporary-after-kill", leftover_temporary

    yield "eval-batch-size-0", lambda: expect_error("eval", "--run-dir", ws.copy_run("bs0"), "--batch-size", 0)
    yield "eval-batch-size-negative", lambda: expect_error("eval", "--run-dir", ws.copy_run("bsn"), "--batch-size", -3)
    yield "eval-unknown-split", lambda: expect_error("eval", "--run-dir", ws.copy_run("split"), "--split", "nope")
    def train_into_dataset():
        data = ws.fresh("data-as-run-dir")
        shutil.copytree(ws.data, data)
        return expect_error("train", "--config", ws.config, "--run-dir", data, "--no-progress", want="dataset folder")
    yield "train-into-dataset-folder", train_into_dataset

    def eval_out_blocked():
        run = ws.copy_run("eval-blocked")
        (run / "metrics-test.json").mkdir()
        return expect_error("eval", "--run-dir", run)
    yield "eval-metrics-path-is-a-folder", eval_out_blocked

    # ---- predict
    shard = ws.data / "test" / "shard-00000.npz"
    yield "predict-count-negative", lambda: expect_error("predict", "--run-dir", ws.run, shard, "--count", -3,
                                                         "--out", ws.fresh("c.png"), want="--count")
    yield "predict-count-0", lambda: expect_error("predict", "--run-dir", ws.run, shard, "--count", 0,
                                                  "--out", ws.fresh("c0.png"), want="--count")
    yield "predict-start-past-end", lambda: expect_error("predict", "--run-dir", ws.run, shard, "--start", 99,
                                                         "--out", ws.fresh("s.png"))
    yield "predict-start-negative", lambda: expect_error("predict", "--run-dir", ws.run, shard, "--start", -5,
                                                         "--out", ws.fresh("sn.png"))

    def labels_above_26():
        path = ws.fresh("labels40.npz")
        with np.load(shard, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
        arrays["labels"] = np.full_like(arrays["labels"], 40)
        np.savez(path, **arrays)
        return expect_error("predict", "--run-dir", ws.run, path, "--out", ws.fresh("l.png"))
    yield "predict-labels-above-26", labels_above_26

    def text_npz():
        path = ws.fresh("text.npz")
        path.write_text("not an npz")
        return expect_error("predict", "--run-dir", ws.run, path, "--out", ws.fresh("t.png"))
    yield "predict-text-file", text_npz
    yield "predict-missing-input", lambda: expect_error("predict", "--run-dir", ws.run, ws.fresh("no.npz"),
                                                        "--out", ws.fresh("no.png"))

    def out_blocked():
        blocker = ws.fresh("blocker")
        blocker.write_text("a file")
        return expect_error("predict", "--run-dir", ws.run, shard, "--out", blocker / "p.png")
    yield "predict-out-under-a-file", out_blocked

    def out_tmp_left():
        out = ws.fresh("panels")
        out.mkdir()
        code, err, tb = rsmp("predict", "--run-dir", ws.run, shard, "--out", out / "p.png")
        if tb or code:
            return ("traceback", tb) if tb else ("silent", err.strip())
        left = sorted(p.name for p in out.iterdir() if p.name not in ("p.png", "p.npz"))
        return ("silent", f"left {left}") if left else ("handled", "no temporary left")
    yield "predict-leaves-no-temporary", out_tmp_left

    # ---- items 2, 8: recordings
    def acc(rec, *extra):
        out = ws.fresh(f"acc-{next(serial)}")
        return expect_error("accumulate", rec, "--out", out, *extra, check=lambda: not (out / "maps.npz").exists())
    yield "accumulate-missing-file", lambda: acc(ws.fresh("absent.mcap"))

    def damaged(name, damage):
        path = ws.fresh(name)
        path.write_bytes(damage(ws.rec.read_bytes()))
        return acc(path)
    yield "accumulate-text-file", lambda: damaged("text.mcap", lambda b: b"not mcap" * 10)
    yield "accumulate-empty-file", lambda: damaged("empty.mcap", lambda b: b"")
    for fraction in (0.1, 0.5, 0.9, 0.99):
        yield f"accumulate-truncated-{fraction}", lambda f=fraction: damaged(f"cut{f}.mcap", lambda b: b[: int(len(b) * f)])
    yield "accumulate-flipped-bytes", lambda: damaged("flip.mcap", lambda b: b[:500] + bytes(x ^ 0x5A for x in b[500:900])
                                                      + b[900:])
    yield "accumulate-missing-topic", lambda: acc(ws.rec, "--pose-topic", "/odom")
    yield "accumulate-duplicate-stamp", lambda: acc(ws.recording("dup", stamps=np.array([0, 500_000_000, 500_000_000])))
    def stamps_out_of_order():  # documented: frames are taken in stamp order, whatever the file order
        out = ws.fresh("acc-order")
        rec = ws.recording("back", stamps=np.array([0, 900_000_000, 400_000_000]))
        code, err, tb = rsmp("accumulate", rec, "--out", out)
        if tb or code:
            return ("traceback", tb) if tb else ("clear", err.strip())
        with np.load(out / "maps.npz", allow_pickle=False) as f:
            ordered = np.array_equal(f["stamps"], [0, 400_000_000, 900_000_000])
        return ("handled", "frames in stamp order") if ordered else ("silent", "frames in file order")
    yield "accumulate-stamps-out-of-order", stamps_out_of_order
    poses = small_episode().poses
    yield "accumulate-outlier-pose-1km", lambda: acc(ws.recording("outlier", poses=poses + [[0, 0, 0], [1000, 0, 0], [0, 0, 0]]))
    yield "accumulate-nan-pose", lambda: acc(ws.recording("nanpose", poses=np.where([[0, 0, 0], [0, 1, 0], [0, 0, 0]], np.nan, poses)))
    yield "accumulate-labels-40", lambda: acc(ws.recording("labels40", semantic=np.full_like(small_episode().semantic, 40)))
    k = small_episode().intrinsics.copy()
    k[0, 0] = np.nan
    yield "accumulate-nan-intrinsics", lambda: acc(ws.recording("nank", intrinsics=k))
    yield "accumulate-stride-0", lambda: acc(ws.rec, "--stride", 0)
    yield "accumulate-every-0", lambda: acc(ws.rec, "--every", 0)
    yield "accumulate-unknown-protocol", lambda: acc(ws.rec, "--protocol", "nope")

    def accumulate_out_is_file():
        out = ws.fresh("acc-file")
        out.write_text("a file")
        return expect_error("accumulate", ws.rec, "--out", out)
    yield "accumulate-out-is-a-file", accumulate_out_is_file

    # ---- items 1, 5: datasets
    build = lambda out, *extra: expect_error(*ws.build_args(out, *extra))
    yield "build-workers-0", lambda: build(ws.fresh("b-w0"), "--workers", 0)
    yield "build-unknown-protocol", lambda: expect_error("build-dataset", "--protocol", "nope", "--out", ws.fresh("b-np"))
    yield "build-source-missing", lambda: build(ws.fresh("b-sm"), "--source", ws.fresh("no-episodes"))

    def empty_source():
        source = ws.fresh("empty-episodes")
        source.mkdir()
        return build(ws.fresh("b-se"), "--source", source)
    yield "build-source-empty", empty_source

    def text_source():
        source = ws.fresh("text-episodes")
        source.mkdir()
        (source / "train_000000.mcap").write_text("not mcap")
        return build(ws.fresh("b-st"), "--source", source)
    yield "build-source-text-mcap", text_source

    def corrupt_build_json():
        out = ws.fresh("b-corrupt")
        shutil.copytree(ws.data, out)
        (out / "build.json").write_text("{broken")
        return build(out)
    yield "build-corrupt-build.json", corrupt_build_json

    def build_out_is_file():
        out = ws.fresh("b-file")
        out.write_text("a file")
        return build(out)
    yield "build-out-is-a-file", build_out_is_file

    def source_without_scene_seeds():
        source = ws.fresh("no-seed-episodes")
        source.mkdir()
        write_episode(str(source / "val_000000.mcap"), small_episode())  # scene_seed -1: no ground truth
        return build(ws.fresh("b-noseed"), "--source", source)
    yield "build-source-without-scene-seed", source_without_scene_seeds

    def source_changed_between_runs():
        source = ws.fresh("sim-source")
        assert rsmp(*sim(source, episodes=3))[0] == 0
        resumed, fresh = ws.fresh("b-resumed"), ws.fresh("b-fresh")
        assert rsmp(*ws.build_args(resumed, "--source", source))[0] == 0
        assert rsmp(*sim(source, episodes=4))[0] == 0  # a new episode
        (source / "val_000001.mcap").unlink()  # and one deleted
        code, err, tb = rsmp(*ws.build_args(resumed, "--source", source))
        if tb or code == 2:
            return ("traceback", tb) if tb else ("clear", err.strip().splitlines()[-1])
        assert rsmp(*ws.build_args(fresh, "--source", source))[0] == 0
        same = (json.loads((resumed / "manifest.json").read_text())["splits"]
                == json.loads((fresh / "manifest.json").read_text())["splits"])
        return ("handled", "rebuilt to match the folder") if same else ("loss", "stale shards kept, reported success")
    yield "build-resume-after-source-changed", source_changed_between_runs

    def split_by_name_only():
        source = ws.fresh("misnamed-source")
        assert rsmp(*sim(source, episodes=1))[0] == 0
        (source / "val_000000.mcap").rename(source / "train_000000.mcap")  # a val scene named train_*
        return expect_error(*ws.build_args(ws.fresh("b-misnamed"), "--source", source), want="filed as")
    yield "build-source-split-by-name", split_by_name_only


    # ---- item 6: simulate
    yield "simulate-episodes-negative", lambda: expect_error(*sim(ws.fresh("sim-neg"), episodes=-1))
    yield "simulate-unknown-split", lambda: expect_error("simulate", "--split", "nope", "--episodes", 1, "--out", ws.fresh("sim-x"))

    def simulate_out_is_file():
        out = ws.fresh("sim-file")
        out.write_text("a file")
        return expect_error(*sim(out))
    yield "simulate-out-is-a-file", simulate_out_is_file

    def simulate_resume_other_settings():
        out = ws.fresh("sim-resume")
        assert rsmp(*sim(out))[0] == 0
        return expect_error(*sim(out, episodes=3, steps=3), want="other settings")
    yield "simulate-resume-other-settings", simulate_resume_other_settings

    def episode_mode():
        out = ws.fresh("sim-mode")
        assert rsmp(*sim(out))[0] == 0
        modes = {oct(p.stat().st_mode & 0o777) for p in out.glob("*.mcap")}
        return ("handled", "0644") if modes == {oct(0o666 & ~current_umask())} else ("silent", f"modes {modes}")
    yield "simulate-episode-file-mode", episode_mode

    # ---- nav
    yield "nav-map-prediction-config", lambda: expect_error("nav", "run", "--config", "experiments/smoke.py:m5",
                                                            "--work", ws.fresh("nav-w"), "--out", ws.fresh("nav-o"),
                                                            want="map-prediction")
    yield "nav-empty-work-folder", lambda: expect_error("nav", "run", "--work", ws.fresh("nav-empty"),
                                                        "--out", ws.fresh("nav-o2"))


@contextlib.contextmanager
def disk_full():
    """Every atomic write (rsmp_jax.files, MCAP episodes) and every append fails with ENOSPC."""
    import builtins
    import errno

    from rsmp_jax import files
    from rsmp_jax.data import mcap_io

    @contextlib.contextmanager
    def full(path, fsync=False):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))
        yield  # noqa: unreachable - a generator for contextmanager

    real_open = builtins.open

    def open_(file, mode="r", *args, **kwargs):
        if "a" in mode:
            raise OSError(errno.ENOSPC, "No space left on device", str(file))
        return real_open(file, mode, *args, **kwargs)

    saved = files.atomic_path, mcap_io.atomic_path
    files.atomic_path = mcap_io.atomic_path = full
    builtins.open = open_
    try:
        yield
    finally:
        files.atomic_path, mcap_io.atomic_path = saved
        builtins.open = real_open


def differing(got: dict, want: dict, ignore=()) -> str:
    """'' if two file trees (name -> bytes) are equal, else which files are extra, missing or differ."""
    extra, missing = sorted(set(got) - set(want)), sorted(set(want) - set(got))
    changed = sorted(k for k in set(got) & set(want) if k not in ignore and got[k] != want[k])
    return "; ".join(f"{what} {names[:3]}" for what, names in (("extra", extra), ("missing", missing),
                                                              ("differ", changed)) if names)


def more_probes(ws: Workspace):
    """Disk full, damaged files at several cut points, protocol sections, option values, kills."""
    shard = ws.data / "test" / "shard-00000.npz"
    train = lambda config, run: expect_error("train", "--config", config, "--run-dir", ws.fresh(run), "--no-progress")

    # ---- a full disk: one line, exit 1, and the same command afterwards gives the clean result
    def full(*argv):
        with disk_full():
            return expect_error(*argv, code_due=1)
    yield "disk-full-train", lambda: full("train", "--config", ws.config, "--run-dir", ws.fresh("full-run"), "--no-progress")
    yield "disk-full-build", lambda: full(*ws.build_args(ws.fresh("full-build")))
    yield "disk-full-simulate", lambda: full(*sim(ws.fresh("full-sim")))
    yield "disk-full-accumulate", lambda: full("accumulate", ws.rec, "--out", ws.fresh("full-acc"))
    yield "disk-full-eval", lambda: full("eval", "--run-dir", ws.copy_run("full-eval"))
    yield "disk-full-predict", lambda: full("predict", "--run-dir", ws.run, shard, "--out", ws.fresh("full.png"))

    def full_then_resume(name, argv, out, reference):
        with disk_full():
            rsmp(*argv)
        code, err, tb = rsmp(*argv)
        if tb or code:
            return ("traceback", tb) if tb else ("silent", err.strip()[-100:])
        got, want = tree(out), tree(reference)
        same = sorted(got) == sorted(want) and all(
            got[k] == want[k] for k in want if k != "log.jsonl") and len(got.get("log.jsonl", b"").splitlines()) == \
            len(want.get("log.jsonl", b"").splitlines())
        return ("handled", "resumed to the clean result") if same else ("loss", f"differs: {sorted(set(got) ^ set(want))}")
    yield "disk-full-then-resume-train", lambda: full_then_resume(
        "t", ["train", "--config", ws.config, "--run-dir", ws.fresh("full-run2"), "--no-progress"], ws.fresh("full-run2"), ws.run)
    yield "disk-full-then-resume-build", lambda: full_then_resume(
        "b", ws.build_args(ws.fresh("full-build2")), ws.fresh("full-build2"), ws.data)

    # ---- damaged files at several cut points
    def damaged_run(name, target, damage):
        run = ws.copy_run(name)
        (run / target).write_bytes(damage((run / target).read_bytes()))
        return expect_error("eval", "--run-dir", run)
    for fraction in (0.05, 0.5, 0.95):
        yield f"eval-checkpoint-cut-{fraction}", lambda f=fraction: damaged_run(
            f"cut-ckpt-{f}", "checkpoint.npz", lambda b: b[: int(len(b) * f)])
    yield "eval-empty-config.json", lambda: damaged_run("empty-config", "config.json", lambda b: b"")
    yield "eval-config.json-not-a-dict", lambda: damaged_run("list-config", "config.json", lambda b: b"[1, 2]")

    def damaged_data(name, target, damage):
        data = ws.fresh(name)
        shutil.copytree(ws.data, data)
        (data / target).write_bytes(damage((data / target).read_bytes()))
        config = ws.config_with(name + "-cfg", lambda s: s.replace(repr(str(ws.data)), repr(str(data))))
        return train(config, name + "-run")
    yield "train-shard-cut-half", lambda: damaged_data("cut-shard", "train/shard-00000.npz", lambda b: b[: len(b) // 2])

    def broken_record():  # only a resumed build reads shard records (and rebuilds that shard); the manifest rules
        out = ws.fresh("cut-record")
        shutil.copytree(ws.data, out)
        (out / "train" / "shard-00000.json").write_text("{broken")
        code, err, tb = rsmp(*ws.build_args(out))
        if tb or code:
            return ("traceback", tb) if tb else ("silent", err.strip()[-100:])
        diff = differing(tree(out), tree(ws.data))
        return ("loss", diff) if diff else ("handled", "shard rebuilt, equal to a clean build")
    yield "build-resume-shard-record-broken", broken_record
    yield "train-manifest-cut", lambda: damaged_data("cut-manifest", "manifest.json", lambda b: b[: len(b) // 3])
    yield "train-manifest-broken", lambda: damaged_data("bad-manifest", "manifest.json", lambda b: b"{broken")
    yield "train-shard-flipped", lambda: damaged_data("flip-shard", "train/shard-00000.npz",
                                                      lambda b: b[:200] + bytes(x ^ 0xFF for x in b[200:260]) + b[260:])

    def log_garbage_mid_file():
        run = ws.copy_run("log-garbage")
        lines = (run / "log.jsonl").read_text().splitlines()
        (run / "log.jsonl").write_text("\n".join(lines[:2] + ["garbage"] + lines[2:]) + "\n")
        (run / "checkpoint.npz").unlink()
        return expect_error("train", "--config", ws.config, "--run-dir", run, "--no-progress")
    yield "train-log-garbage-mid-file", log_garbage_mid_file

    # ---- protocol sections and option values
    protocols = ws.fresh("bad-protocols.py")
    protocols.write_text(PROTOCOLS + """
BAD = {"map_sise": {"mapping": {"map_sise": 32}}, "resolution": {"mapping": {"resolution": -0.1}},
       "stepz": {"sim": {"stepz": 2}}, "maps": {"maps": {"train": -1, "val": 1, "test": 1}},
       "sampling": {"sampling": "all"}, "shard0": {"episodes_per_shard": 0}}
_good = get_config
def get_config(name):
    return {**_good(name), **BAD.get(name, {})}
""")
    for name in ("map_sise", "resolution", "stepz", "maps", "sampling", "shard0"):
        yield f"build-protocol-{name}", lambda n=name: expect_error(
            "build-dataset", "--protocol", n, "--protocols", protocols, "--out", ws.fresh(f"bp-{n}"))
    yield "accumulate-protocol-resolution", lambda: expect_error(
        "accumulate", ws.rec, "--protocol", "resolution", "--protocols", protocols, "--out", ws.fresh("ap"))
    yield "accumulate-protocols-missing", lambda: expect_error(
        "accumulate", ws.rec, "--protocols", ws.fresh("none.py"), "--out", ws.fresh("ap2"))
    for flag, value in (("--size", 4), ("--pitch", 90), ("--pose-noise", -1), ("--episodes-per-scene", 0),
                        ("--workers", 0), ("--steps", 0)):
        yield f"simulate{flag}={value}", lambda f=flag, v=value: expect_error(*sim(ws.fresh(f"sim{f}"))[:-2], f, v,
                                                                              "--out", ws.fresh(f"sim{f}"))
    yield "simulate-episodes-not-a-number", lambda: expect_error("simulate", "--split", "val", "--episodes", "many",
                                                                 "--out", ws.fresh("sim-nan"))

    def npz(name, **arrays):
        path = ws.fresh(name + ".npz")
        np.savez(path, **arrays)
        return path
    rng = np.random.default_rng(0)
    maps32 = rng.dirichlet(np.ones(27), (2, 32, 32)).astype(np.float32)
    yield "predict-map-20-classes", lambda: expect_error("predict", "--run-dir", ws.run, npz("c20", map=maps32[..., :20]),
                                                         "--out", ws.fresh("c20.png"))
    yield "predict-maps-of-another-size", lambda: expect_error(
        "predict", "--run-dir", ws.run, npz("s64", map=rng.dirichlet(np.ones(27), (2, 64, 64)).astype(np.float32)),
        "--out", ws.fresh("s64.png"))
    yield "predict-observed-wrong-shape", lambda: expect_error(
        "predict", "--run-dir", ws.run, npz("obs", map=maps32, observed=np.ones((2, 16, 16), bool)),
        "--out", ws.fresh("obs.png"))
    yield "predict-no-map-key", lambda: expect_error("predict", "--run-dir", ws.run, npz("nomap", labels=np.zeros(3)),
                                                     "--out", ws.fresh("nomap.png"))
    yield "preview-missing-file", lambda: expect_error("preview", ws.fresh("none.mcap"), "--out", ws.fresh("pv.png"))
    yield "preview-out-is-a-folder", lambda: expect_error("preview", ws.rec, "--out", ws.root)

    # ---- config files
    for name, body in (("list", "return [1, 2]"), ("set", "return {'name': {1, 2}}"), ("raises", "raise KeyError('m9')")):
        def probe(name=name, body=body):
            path = ws.fresh(f"cfg-{name}.py")
            path.write_text(f"def get_config(arg=None):\n    {body}\n")
            return train(path, f"cfg-{name}-run")
        yield f"config-get_config-{name}", probe

    def nav_typo():
        path = ws.fresh("nav-typo.py")
        path.write_text("import sys\nsys.path.insert(0, 'experiments')\nfrom nav import get_config as base\n"
                        "def get_config(arg=None):\n    c = base('smoke')\n    c['control']['sped'] = 1\n    return c\n")
        return expect_error("nav", "run", "--config", path, "--work", ws.fresh("nav-typo-w"), "--out", ws.fresh("nt"),
                            want="sped")
    yield "nav-typo-key", nav_typo

    # ---- kills at seeded random points (subprocesses), then the same command: equal to a clean run
    from test_fault_injection import rsmp as rsmp_subprocess

    environ = {**os.environ, "JAX_PLATFORMS": "cpu", "JAX_COMPILATION_CACHE_DIR": str(ws.root / "jax-cache"),
               "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0", "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0"}
    rng_kill = np.random.default_rng(11)

    def killed_build(shards, delay):
        out = ws.fresh(f"killed-build-{shards}")
        done = lambda: len(list(out.glob("*/shard-*.json"))) >= shards
        killed = rsmp_subprocess([str(a) for a in ws.build_args(out)], environ, kill_when=done, delay_s=delay) != 0
        code, err, tb = rsmp(*ws.build_args(out))
        if tb or code:
            return ("traceback", tb) if tb else ("silent", err.strip()[-100:])
        diff = differing(tree(out), tree(ws.data))
        return ("loss", diff) if diff else ("handled", f"{'killed' if killed else 'finished before the kill'}, "
                                                       "equal to a clean build")
    for shards in sorted(rng_kill.choice(6, 3, replace=False)):
        yield f"kill-build-after-{shards}-shards", lambda k=shards, d=rng_kill.uniform(0, 0.4): killed_build(k, d)

    long_config = ws.fresh("long.py")  # 600 steps, so that a kill lands mid-run
    long_config.write_text(CONFIG.format(root=str(ws.data)))
    reference = ws.fresh("long-run")

    def killed_train(records, delay):
        if not reference.is_dir():
            assert rsmp("train", "--config", long_config, "--run-dir", reference, "--no-progress")[0] == 0
        run = ws.fresh(f"killed-run-{records}")
        log = run / "log.jsonl"
        logged = lambda: log.is_file() and log.read_bytes().count(b"\n") >= records
        killed = rsmp_subprocess(["train", "--config", str(long_config), "--run-dir", str(run), "--no-progress"],
                                 environ, kill_when=logged, delay_s=delay) != 0
        code, err, tb = rsmp("train", "--config", long_config, "--run-dir", run, "--no-progress")
        if tb or code:
            return ("traceback", tb) if tb else ("silent", err.strip()[-100:])
        diff = differing(tree(run), tree(reference), ignore=("log.jsonl",))  # its times differ
        return ("loss", diff) if diff else ("handled", f"{'killed' if killed else 'finished before the kill'}, "
                                                       "equal to a clean run")
    for records in sorted(1 + rng_kill.choice(299, 3, replace=False)):
        yield f"kill-train-after-{records}-records", lambda k=records, d=rng_kill.uniform(0, 0.02): killed_train(k, d)


def current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="", help="run the probes whose name contains this")
    parser.add_argument("--skip", default=None, help="skip the probes whose name contains this (e.g. 'outlier' "
                                                     "on old code, which asks for 43 GB)")
    args = parser.parse_args()
    counts = {}
    with tempfile.TemporaryDirectory(prefix="rsmp-probes-") as tmp:
        ws = Workspace(Path(tmp))
        for name, probe in itertools.chain(probes(ws), more_probes(ws)):
            if args.only not in name or (args.skip and args.skip in name):
                continue
            try:
                outcome, detail = probe()
            except Exception:  # noqa: BLE001 - a probe's own setup failing is reported, not hidden
                outcome, detail = "probe-error", traceback.format_exc(limit=-1).strip().splitlines()[-1]
            counts[outcome] = counts.get(outcome, 0) + 1
            print(f"{outcome:10s} {name:40s} {detail[:150]}", flush=True)
    print(f"\n{sum(counts.values())} probes: " + ", ".join(f"{counts.get(k, 0)} {k}" for k in
          ("clear", "traceback", "silent", "loss", "handled", "probe-error")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
