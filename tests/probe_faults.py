"""Probes of faults and bad input (issues 9 and 35), as a new user would try them; counts the outcomes.

    .venv/bin/python tests/probe_faults.py [--only SUBSTRING] [--skip SUBSTRING,...]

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
from rsmp_jax.configs import REPOSITORY  # noqa: E402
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


@contextlib.contextmanager
def read_only(folder: Path):
    """`folder` (made if missing) refusing new files for the block, root included (chmod, then chattr +i)."""
    folder.mkdir(parents=True, exist_ok=True)
    os.chmod(folder, 0o555)
    immutable = os.geteuid() == 0 and subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode == 0
    try:
        yield folder
    finally:
        if immutable:
            subprocess.run(["chattr", "-i", str(folder)], check=True)
        os.chmod(folder, 0o755)


@contextlib.contextmanager
def file_size_limit(nbytes: int):
    """`ulimit -f` for this process: a write past `nbytes` fails with EFBIG (Python ignores SIGXFSZ)."""
    import resource

    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))


def expect_refusal(call, want=None) -> tuple:
    """A library call where bad input is due: UserError -> clear, another exception -> traceback."""
    from rsmp_jax.errors import UserError

    try:
        call()
    except UserError as err:
        if want is not None and want not in str(err):
            return "silent", f"refused for another reason: {err}"
        return "clear", str(err).splitlines()[0]
    except Exception:  # noqa: BLE001 - the probe counts them
        return "traceback", traceback.format_exc(limit=-1).strip().splitlines()[-1]
    return "silent", "accepted"


def unchanged(*paths):
    """-> check(): every path still has its bytes of now (an input an output must never overwrite)."""
    before = {p: Path(p).read_bytes() for p in paths}
    return lambda: all(Path(p).read_bytes() == b for p, b in before.items())


def dead_pid() -> int:
    return int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                              text=True).stdout)


def part_two_probes(ws: Workspace):
    """Issue 35: outputs onto inputs, failed writes, config exceptions, array checks, memory bounds,
    divergence, failed starts, temporaries; each class with cases of its own."""
    shard = ws.data / "test" / "shard-00000.npz"
    train = lambda config, run, **kw: expect_error("train", "--config", config, "--run-dir", run, "--no-progress", **kw)
    topology_cmd = lambda out, *extra: ("nav", "topology", "--config", "experiments/nav.py:smoke", "--out", out, *extra)

    # ---- outputs never overwrite an input (a loss when one does)
    def onto_input(argv_of, inputs_of, want="is the input"):
        def probe():
            inputs = inputs_of()
            same = unchanged(*inputs)
            outcome = expect_error(*argv_of(inputs), check=same, want=want)
            return ("loss", f"an input was overwritten: {outcome[1][:80]}") if not same() else outcome
        return probe

    def copied(name, source):  # name: FOLDER/FILE or FILE
        folder, _, file = name.rpartition("/")
        path = ws.fresh(folder) / file if folder else ws.fresh(name)
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(source, path)
        return path
    yield "out-onto-input-predict-npz-beside-png", onto_input(
        lambda i: ("predict", "--run-dir", ws.run, i[0], "--out", i[0].with_suffix(".png")),
        lambda: [copied("oi1/shard-00000.npz", shard)])
    yield "out-onto-input-predict-png-is-the-npz", onto_input(
        lambda i: ("predict", "--run-dir", ws.run, i[0], "--out", i[0]), lambda: [copied("oi2/s.npz", shard)])
    yield "out-onto-input-predict-the-checkpoint", onto_input(
        lambda i: ("predict", "--run-dir", i[0].parent, shard, "--out", i[0].with_suffix(".png")),
        lambda: [ws.copy_run("oi3") / "checkpoint.npz"])
    def shipped_copy():
        folder = ws.fresh("oi4")
        shutil.copytree(REPOSITORY / "rsmp_jax" / "pretrained", folder)
        return [folder / "model.npz"]
    yield "out-onto-input-predict-shipped-model.npz", onto_input(
        lambda i: ("predict", "--run-dir", i[0].parent, shard, "--out", i[0].with_suffix(".png")), shipped_copy)
    yield "out-onto-input-predict-beside-checkpoint", onto_input(
        lambda i: ("predict", "--run-dir", ws.run, "--beside", i[0].parent, shard, "--out", i[0].with_suffix(".png")),
        lambda: [ws.copy_run("oi5") / "checkpoint.npz"])
    yield "out-onto-input-preview", onto_input(lambda i: ("preview", i[0], "--out", i[0]), lambda: [copied("oi6.mcap", ws.rec)])
    yield "out-onto-input-accumulate-maps.npz", onto_input(
        lambda i: ("accumulate", i[0], "--out", i[0].parent), lambda: [copied("oi7/maps.npz", ws.rec)])
    yield "out-onto-input-accumulate-final.png", onto_input(
        lambda i: ("accumulate", i[0], "--out", i[0].parent), lambda: [copied("oi8/final.png", ws.rec)])
    yield "out-onto-input-topology", onto_input(
        lambda i: topology_cmd(i[0], "--topology", i[0]), lambda: [write_topology(ws.fresh("oi9.json"))])
    yield "out-onto-input-knockout-json", onto_input(
        lambda i: ("knockout", "--run-dir", i[0].parent, "--out", i[0].with_suffix(".md")),
        lambda: [ws.copy_run("oi10") / "config.json"])
    readme = lambda name: [copied(f"{name}/README.md", REPOSITORY / "README.md")]
    yield "out-onto-input-summary-readme", onto_input(
        lambda i: ("summary", "--runs", ws.fresh("no-runs"), "--out", i[0], "--readme", i[0]), lambda: readme("oi11"))
    yield "out-onto-input-summary-tables-file", onto_input(
        lambda i: ("summary", "--runs", ws.fresh("no-runs"), "--out", i[0], "--tables", i[0]),
        lambda: [copied("oi12/map_prediction.py", REPOSITORY / "experiments" / "map_prediction.py")])
    yield "out-onto-input-simulate-preview", lambda: _simulate_preview_onto_episode(ws)
    yield "out-onto-input-build-into-source", lambda: _build_into_source(ws)

    # ---- failed writes: one line naming the file (read-only, folder in the way, parent a file, size limit, full disk)
    def ro(name, argv_of, code_due=2):
        def probe():
            with read_only(ws.fresh(name)) as folder:
                return expect_error(*argv_of(folder), code_due=code_due)
        return probe
    yield "read-only-predict", ro("ro-predict", lambda f: ("predict", "--run-dir", ws.run, shard, "--out", f / "p.png"))
    yield "read-only-preview", ro("ro-preview", lambda f: ("preview", ws.rec, "--out", f / "p.png"))
    yield "read-only-accumulate", ro("ro-acc", lambda f: ("accumulate", ws.rec, "--out", f / "acc"))
    yield "read-only-simulate", ro("ro-sim", lambda f: sim(f / "eps"))
    yield "read-only-build", ro("ro-build", lambda f: ws.build_args(f / "maps"))
    yield "read-only-train", ro("ro-train", lambda f: ("train", "--config", ws.config, "--run-dir", f / "run", "--no-progress"))
    yield "read-only-topology", ro("ro-topo", lambda f: topology_cmd(f / "t.json"))
    yield "read-only-tables", ro("ro-tables", lambda f: ("tables", "--runs", ws.fresh("no-runs"), "--out", f / "t"))
    yield "read-only-figures", ro("ro-figures", lambda f: ("figures", "--runs", ws.fresh("no-runs"), "--out", f / "f"))
    yield "read-only-knockout", ro("ro-ko", lambda f: ("knockout", "--run-dir", ws.run, "--split", "test", "--out", f / "k.md"))

    def ro_run_dir():  # eval writes into the run directory itself
        run = ws.copy_run("ro-eval")
        with read_only(run):
            return expect_error("eval", "--run-dir", run)
    yield "read-only-eval-run-dir", ro_run_dir

    def ro_while_writing():  # writable when checked, read-only by the time of the write
        from rsmp_jax.sim import commands

        folder = ws.fresh("ro-late")
        folder.mkdir()
        real = commands.check_writable
        commands.check_writable = lambda *a, **k: None
        try:
            with read_only(folder):
                return expect_error("preview", ws.rec, "--out", folder / "p.png", want="p.png")
        finally:
            commands.check_writable = real
    yield "read-only-after-the-check", ro_while_writing

    def folder_in_way(name, argv_of, blocker):
        def probe():
            base = ws.fresh(name)
            (base / blocker).mkdir(parents=True)
            return expect_error(*argv_of(base))
        return probe
    yield "folder-in-the-way-predict-npz", folder_in_way("fw1", lambda b: ("predict", "--run-dir", ws.run, shard, "--out", b / "p.png"), "p.npz")
    yield "folder-in-the-way-accumulate", folder_in_way("fw2", lambda b: ("accumulate", ws.rec, "--out", b), "maps.npz")
    yield "folder-in-the-way-topology", folder_in_way("fw3", lambda b: topology_cmd(b / "t.json"), "t.json")
    yield "folder-in-the-way-knockout-json", folder_in_way(
        "fw4", lambda b: ("knockout", "--run-dir", ws.run, "--split", "test", "--out", b / "k.md"), "k.json")
    yield "folder-in-the-way-simulate-preview", folder_in_way("fw5", lambda b: (*sim(b / "eps"), "--preview", b / "p.png"), "p.png")
    yield "folder-in-the-way-eval-md", lambda: _eval_md_folder(ws)

    def under_a_file(name, argv_of):
        def probe():
            blocker = ws.fresh(name)
            blocker.write_text("a file")
            return expect_error(*argv_of(blocker))
        return probe
    yield "parent-is-a-file-simulate", under_a_file("pf1", lambda f: sim(f / "eps"))
    yield "parent-is-a-file-accumulate", under_a_file("pf2", lambda f: ("accumulate", ws.rec, "--out", f / "acc"))
    yield "parent-is-a-file-train", under_a_file("pf3", lambda f: ("train", "--config", ws.config, "--run-dir", f / "r", "--no-progress"))
    yield "parent-is-a-file-build", under_a_file("pf4", lambda f: ws.build_args(f / "maps"))
    yield "parent-is-a-file-topology", under_a_file("pf5", lambda f: topology_cmd(f / "t.json"))
    yield "parent-is-a-file-preview", under_a_file("pf6", lambda f: ("preview", ws.rec, "--out", f / "p.png"))
    yield "parent-is-a-file-summary", under_a_file("pf8", lambda f: ("summary", "--runs", ws.fresh("no-runs"), "--out", f / "s.md"))
    yield "parent-is-a-file-ablation-runs", under_a_file("pf9", lambda f: ("ablation", "--runs", f / "runs", "--out", ws.fresh("pf9-out"),
                                                                           "--records", ws.fresh("pf9-rec")))
    yield "parent-is-a-file-knockout", under_a_file("pf7", lambda f: ("knockout", "--run-dir", ws.run, "--out", f / "k.md"))

    def missing_parents():  # documented: writers make missing folders
        out = ws.fresh("deep") / "a" / "b" / "p.png"
        code, err, tb = rsmp("predict", "--run-dir", ws.run, shard, "--out", out)
        if tb or code:
            return ("traceback", tb) if tb else ("silent", err.strip()[-100:])
        return ("handled", "folders made") if out.is_file() and out.with_suffix(".npz").is_file() else ("silent", "no output")
    yield "missing-parents-predict", missing_parents

    def size_limit(argv, limit=20_000):
        with file_size_limit(limit):
            outcome = expect_error(*argv, code_due=1, want="file-size limit")
        return outcome if outcome[0] != "clear" or "/" in outcome[1] else ("silent", f"no file named: {outcome[1]}")
    yield "file-size-limit-simulate", lambda: size_limit(sim(ws.fresh("fs-sim"), steps=3), 600)
    yield "file-size-limit-train", lambda: size_limit(("train", "--config", ws.config, "--run-dir", ws.fresh("fs-run"), "--no-progress"), 2000)
    yield "file-size-limit-build", lambda: size_limit(ws.build_args(ws.fresh("fs-build")), 5000)
    yield "file-size-limit-accumulate", lambda: size_limit(("accumulate", ws.rec, "--out", ws.fresh("fs-acc")), 5000)
    yield "file-size-limit-predict", lambda: size_limit(("predict", "--run-dir", ws.run, shard, "--out", ws.fresh("fs.png")), 5000)
    yield "file-size-limit-preview", lambda: size_limit(("preview", ws.rec, "--out", ws.fresh("fs-pv.png")), 5000)
    yield "file-size-limit-eval", lambda: size_limit(("eval", "--run-dir", ws.copy_run("fs-eval")), 500)
    yield "file-size-limit-topology", lambda: size_limit(topology_cmd(ws.fresh("fs-t.json")), 100)

    def size_limit_then_resume(name, argv_of, reference_of, limit):
        def probe():
            out = ws.fresh(name)
            with file_size_limit(limit):
                first = rsmp(*argv_of(out))
            if first[2]:
                return "traceback", first[2]
            code, err, tb = rsmp(*argv_of(out))
            if tb or code:
                return ("traceback", tb) if tb else ("silent", err.strip()[-100:])
            diff = differing(tree(out), reference_of(), ignore=("log.jsonl",))
            return ("loss", diff) if diff else ("handled", f"exit {first[0]} at the limit, then resumed to the clean result")
        return probe
    yield "file-size-limit-then-resume-train", size_limit_then_resume(
        "fsr-run", lambda out: ("train", "--config", ws.config, "--run-dir", out, "--no-progress"), lambda: tree(ws.run), 2000)
    yield "file-size-limit-then-resume-build", size_limit_then_resume(
        "fsr-build", ws.build_args, lambda: tree(ws.data), 8000)

    def full_names_file(argv):
        with disk_full():
            outcome = expect_error(*argv, code_due=1)
        return outcome if outcome[0] != "clear" or "/" in outcome[1] else ("silent", f"no file named: {outcome[1]}")
    yield "disk-full-names-file-preview", lambda: full_names_file(("preview", ws.rec, "--out", ws.fresh("df.png")))
    yield "disk-full-names-file-topology", lambda: full_names_file(topology_cmd(ws.fresh("df.json")))
    yield "disk-full-names-file-accumulate", lambda: full_names_file(("accumulate", ws.rec, "--out", ws.fresh("df-acc")))
    yield "disk-full-names-file-train-log", lambda: _full_log(ws)

    # ---- config files: any exception of the user's file is one line naming it
    def config_file(name, body, command="train"):
        def probe():
            path = ws.fresh(f"{name}.py")
            path.write_text(body)
            argv = {"train": ("train", "--config", path, "--run-dir", ws.fresh(name + "-run"), "--no-progress"),
                    "protocols": ("build-dataset", "--protocol", "fi", "--protocols", path, "--out", ws.fresh(name + "-b")),
                    "accumulate": ("accumulate", ws.rec, "--protocols", path, "--out", ws.fresh(name + "-a")),
                    "nav": ("nav", "topology", "--config", f"{path}:smoke", "--out", ws.fresh(name + ".json")),
                    "tables": ("tables", "--tables", path, "--runs", ws.fresh(name + "-runs"), "--out", ws.fresh(name + "-t"))}[command]
            return expect_error(*argv, want=str(path.name))
        return probe
    ok = "def get_config(arg=None):\n    return {}\n"
    for name, body, command in (
            ("cfg-import-missing", "import no_such_module_35\n" + ok, "train"),
            ("cfg-from-import-missing", "from map_prediction import no_such_name\n" + ok, "train"),
            ("cfg-zero-division", "def get_config(arg=None):\n    return 1 / 0\n", "train"),
            ("cfg-name-error", "def get_config(arg=None):\n    return undefined_35\n", "train"),
            ("cfg-type-error-arity", "def get_config():\n    return {}\n", "train"),
            ("cfg-runtime-error-at-import", "raise RuntimeError('not today')\n" + ok, "train"),
            ("cfg-attribute-error", "import os\ndef get_config(arg=None):\n    return os.no_such\n", "train"),
            ("cfg-recursion", "def get_config(arg=None):\n    return get_config(arg)\n", "train"),
            ("cfg-assert", "assert False, 'configured wrong'\n" + ok, "train"),
            ("cfg-index-error", "def get_config(arg=None):\n    return [][3]\n", "train"),
            ("protocols-import-missing", "import no_such_module_35\n" + ok, "protocols"),
            ("protocols-zero-division", "def get_config(arg=None):\n    return 1 / 0\n", "protocols"),
            ("accumulate-protocols-name-error", "def get_config(arg=None):\n    return nope\n", "accumulate"),
            ("nav-config-import-missing", "import no_such_module_35\n" + ok, "nav"),
            ("nav-config-type-error", "def get_config(arg=None):\n    return len(5)\n", "nav"),
            ("tables-file-import-missing", "import no_such_module_35\nTABLES = {}\n", "tables")):
        yield f"config-exception-{name}", config_file(name, body, command)

    def not_utf8():
        path = ws.fresh("cfg-latin1.py")
        path.write_bytes(b"# caf\xe9\n" + ok.encode())
        return train(path, ws.fresh("latin1-run"))
    yield "config-exception-not-utf8", not_utf8

    def config_is_folder():
        path = ws.fresh("cfg-folder.py")
        path.mkdir()
        return train(path, ws.fresh("cfgdir-run"))
    yield "config-file-is-a-folder", config_is_folder

    # ---- array inputs: shape, dtype, finiteness, range
    rng = np.random.default_rng(35)
    maps32 = rng.dirichlet(np.ones(27), (2, 32, 32)).astype(np.float32)
    def npz(name, **arrays):
        path = ws.fresh(name + ".npz")
        np.savez(path, **arrays)
        return path
    predict_npz = lambda name, want=None, **arrays: expect_error(
        "predict", "--run-dir", ws.run, npz(name, **arrays), "--out", ws.fresh(name + "-out.png"), want=want)
    labels = maps32.argmax(-1).astype(np.uint8)
    for name, arrays, want in (
            ("negative", dict(map=maps32 - 0.01), "below 0"),
            ("doubled", dict(map=2 * maps32), "sums to"),
            ("halved", dict(map=0.5 * maps32), "sums to"),
            ("nan", dict(map=np.where(maps32 > 0.1, np.nan, maps32)), "non-finite"),
            ("inf", dict(map=np.where(maps32 > 0.1, np.inf, maps32)), "non-finite"),
            ("int", dict(map=(maps32 * 100).astype(np.int32)), "dtype"),
            ("bool", dict(map=maps32 > 0.1), "dtype"),
            ("complex", dict(map=maps32.astype(np.complex64)), "dtype"),
            ("string", dict(map=np.array(["a", "b"])), None),
            ("5d", dict(map=maps32[None]), "shape"),
            ("2d", dict(map=maps32[0, 0]), "shape"),
            ("labels-float", dict(map=maps32, labels=labels.astype(np.float32) + 0.5), "labels"),
            ("labels-negative", dict(map=maps32, labels=labels.astype(np.int16) - 1), "labels"),
            ("observed-2", dict(map=maps32, observed=np.full((2, 32, 32), 2, np.uint8)), "observed"),
            ("observed-float", dict(map=maps32, observed=np.full((2, 32, 32), 0.5, np.float32)), "observed"),
            ("logits-not-probabilities", dict(map=np.log(maps32)), "below 0")):
        yield f"array-predict-map-{name}", lambda n=name, a=arrays, w=want: predict_npz(f"arr-{n}", want=w, **a)
    yield "array-predict-no-maps", lambda: predict_npz("arr-empty", map=maps32[:0])

    def disguised(name, data, want):
        path = ws.fresh(name)
        path.write_bytes(data)
        return expect_error("predict", "--run-dir", ws.run, path, "--out", ws.fresh(name + "-out.png"), want=want)
    png = ws.fresh("real.png")
    from rsmp_jax.files import write_image
    write_image(png, np.zeros((4, 4, 3), np.uint8))
    yield "input-kind-predict-png", lambda: disguised("p.npz", png.read_bytes(), "PNG")
    yield "input-kind-predict-jpeg", lambda: disguised("j.npz", b"\xff\xd8\xff\xe0" + bytes(100), "JPEG")
    yield "input-kind-predict-npy", lambda: disguised("a.npz", _npy_bytes(maps32), ".npy")
    yield "input-kind-predict-mcap-named-npz", lambda: disguised("m.npz", ws.rec.read_bytes(), "MCAP")
    yield "input-kind-predict-empty", lambda: disguised("e.npz", b"", "empty")
    yield "input-kind-predict-folder", lambda: expect_error("predict", "--run-dir", ws.run, ws.root, "--out",
                                                             ws.fresh("pf.png"), want="is a folder")
    yield "input-kind-accumulate-folder", lambda: expect_error("accumulate", ws.root, "--out", ws.fresh("af"), want="is a folder")
    yield "input-kind-preview-folder", lambda: expect_error("preview", ws.root, "--out", ws.fresh("pvf.png"), want="is a folder")
    yield "input-kind-accumulate-npz", lambda: expect_error("accumulate", shard, "--out", ws.fresh("anpz"))

    spec = json.loads(write_topology(ws.fresh("base-topology.json")).read_text())
    def topology_probe(name, edit, want):
        def probe():
            bad = json.loads(json.dumps(spec))
            edit(bad)
            path = ws.fresh(f"topo-{name}.json")
            path.write_text(json.dumps(bad))
            return expect_error(*topology_cmd(ws.fresh(f"topo-{name}-out.json"), "--topology", path), want=want)
        return probe
    for name, edit, want in (
            ("along-string", lambda s: s["doors"][0].update(along_m="far"), "along_m"),
            ("along-nan", lambda s: s["doors"][0].update(along_m=float("nan")), "along_m"),
            ("along-inf", lambda s: s["doors"][0].update(along_m=float("inf")), "along_m"),
            ("along-bool", lambda s: s["doors"][0].update(along_m=True), "along_m"),
            ("along-list", lambda s: s["doors"][0].update(along_m=[1]), "along_m"),
            ("room-list", lambda s: s["doors"][0].update(room=["x"]), "room"),
            ("side-number", lambda s: s["doors"][0].update(side=1), "side"),
            ("regions-string", lambda s: s.update(regions="R1A"), "regions"),
            ("regions-twice", lambda s: s.update(regions=s["regions"] + s["regions"][:1]), "twice"),
            ("doors-dict", lambda s: s.update(doors={"room": "x"}), "doors"),
            ("doors-of-numbers", lambda s: s.update(doors=[1, 2]), "doors"),
            ("corner-turn-list", lambda s: s.update(corners=[{"from": s["regions"][0], "to": s["regions"][1], "turn": ["left"]}]), "turn"),
            ("corner-from-number", lambda s: s.update(corners=[{"from": 3, "to": s["regions"][1], "turn": "left"}]), "from"),
            ("top-level-list", lambda s: (s.clear(), None), "corridors"),
            ("corridor-number", lambda s: s.update(corridors=[7]), "corridors")):
        yield f"array-topology-{name}", topology_probe(name, edit, want)

    def topology_top_list():
        path = ws.fresh("topo-list.json")
        path.write_text("[1, 2]")
        return expect_error(*topology_cmd(ws.fresh("topo-list-out.json"), "--topology", path))
    yield "array-topology-file-is-a-list", topology_top_list

    def nav_images(name, damage):
        root = ws.fresh(name)
        for k, cls in enumerate(("a", "b")):
            (root / "prm" / cls).mkdir(parents=True)
            write_image(root / "prm" / cls / "x.png", np.full((8, 8, 3), 40 * k, np.uint8))
        bad = root / "prm" / "a" / "x.png"
        bad.write_bytes(damage(bad.read_bytes()))
        return expect_error("nav", "train", "--images", root, "--config", "experiments/nav.py:smoke", "--work",
                            ws.fresh(name + "-work"), want="x.png")
    yield "nav-images-truncated-png", lambda: nav_images("img-cut", lambda b: b[:30])
    yield "nav-images-empty-png", lambda: nav_images("img-empty", lambda b: b"")
    yield "nav-images-text-as-png", lambda: nav_images("img-text", lambda b: b"not an image" * 9)

    def nav_cache(name, target, damage):
        def probe():
            from rsmp_jax.files import write_npz

            work = ws.fresh(name)
            work.mkdir()
            write_npz(work / target, {"meta": np.array("{}"), "x": np.zeros((64, 64), np.float32)})
            (work / target).write_bytes(damage((work / target).read_bytes()))
            stage = ("train",) if target == "dataset.npz" else ("predict", png)  # predict reads the heads first
            return expect_error("nav", *stage, "--config", "experiments/nav.py:smoke", "--work", work,
                                "--out", ws.fresh(name + "-out"), want=target)
        return probe
    yield "nav-dataset.npz-truncated", nav_cache("nav-cut", "dataset.npz", lambda b: b[:300])
    yield "nav-dataset.npz-flipped", nav_cache("nav-flip", "dataset.npz", lambda b: b[:100] + bytes(x ^ 0xFF for x in b[100:200]) + b[200:])
    yield "nav-dataset.npz-empty", nav_cache("nav-empty-cache", "dataset.npz", lambda b: b"")
    yield "nav-heads.npz-truncated", nav_cache("nav-heads-cut", "heads.npz", lambda b: b[:300])

    episode = small_episode()
    rec = lambda name, **changes: ws.recording(name, **changes)
    acc = lambda path, *extra, want=None: expect_error("accumulate", path, "--out", ws.fresh(f"acc2-{Path(path).stem}"),
                                                       *extra, want=want)
    yield "recording-mpcat40-on-our-recording", lambda: acc(rec("ours", scene_seed=3), "--mpcat40", want="--mpcat40")
    yield "recording-mpcat40-ids-above-41", lambda: acc(rec("m45", semantic=np.full_like(episode.semantic, 45)), "--mpcat40")
    def no_return(name, depth):  # documented (rsmp_jax.mapping.projection): such a pixel is no evidence
        code, err, tb = rsmp("accumulate", rec(name, depth=depth), "--out", ws.fresh(f"acc2-{name}"))
        if tb or code:
            return ("traceback", tb) if tb else ("silent", f"refused: {err.strip()[-100:]}")
        return "handled", "pixels without a return (no evidence), as documented"
    yield "recording-depth-nan", lambda: no_return("dnan", np.where(episode.depth > 2, np.nan, episode.depth))
    yield "recording-depth-negative", lambda: no_return("dneg", -episode.depth)
    yield "recording-pose-inf", lambda: acc(rec("pinf", poses=np.where([[0, 0, 0], [1, 0, 0], [0, 0, 0]], np.inf, episode.poses)))
    k = episode.intrinsics.copy()
    k[0, 0] = -k[0, 0]
    yield "recording-negative-focal", lambda: acc(rec("kneg", intrinsics=k))

    # ---- counts, sizes and batches bounded by the memory they imply
    yield "memory-simulate-size-100000", lambda: expect_error(*sim(ws.fresh("m-sim"))[:-4], "--size", 100000, "--out",
                                                              ws.fresh("m-sim"), want="GiB")
    yield "memory-simulate-steps-1e9", lambda: expect_error(*sim(ws.fresh("m-steps"), steps=10 ** 9), want="GiB")
    yield "memory-simulate-workers-1e4", lambda: expect_error(*sim(ws.fresh("m-wk")), "--size", 128, "--workers", 10 ** 4,
                                                              want="GiB")
    yield "memory-eval-batch-1e6", lambda: expect_error("eval", "--run-dir", ws.copy_run("m-eval"), "--batch-size", 10 ** 6,
                                                        want="GiB")
    yield "memory-train-width-64", lambda: train(
        ws.config_with("m-w64", lambda s: s.replace('"model": {"name": "tiny"}', '"model": {"name": "l2m_unet", "num_classes": 27, "width": 64}')),
        ws.fresh("m-w64-run"), want="GiB")
    protocols = ws.fresh("memory-protocols.py")
    protocols.write_text(PROTOCOLS + """
BIG = {"canvas": {"mapping": {"map_size": 32, "canvas_size": 96, "max_canvas_size": 1000000}},
       "camera": {"sim": {"steps": 2, "camera": {"width": 100000, "height": 100000}}},
       "map": {"mapping": {"map_size": 200000, "canvas_size": 400000, "max_canvas_size": 400000}}}
_fi = get_config
def get_config(name):
    return {**_fi("fi"), **BIG[name], "name": name}
""")
    for name in ("canvas", "camera", "map"):
        yield f"memory-build-protocol-{name}", lambda n=name: expect_error(
            "build-dataset", "--protocol", n, "--protocols", protocols, "--out", ws.fresh(f"m-b-{n}"), want="GiB")
    yield "memory-accumulate-protocol-canvas", lambda: expect_error(
        "accumulate", ws.rec, "--protocol", "canvas", "--protocols", protocols, "--out", ws.fresh("m-acc"), want="GiB")
    yield "memory-build-workers-1e4", lambda: expect_error(*ws.build_args(ws.fresh("m-bw")), "--workers", 10 ** 4, want="GiB")

    # ---- a diverging run stops in one line and keeps its last good checkpoint
    def diverging(name, lr, checkpoint_every="3"):
        def probe():
            config = ws.config_with(name, lambda s: s.replace('"learning_rate": 1e-2', f'"learning_rate": {lr}')
                                    .replace('"checkpoint_every": 3', f'"checkpoint_every": {checkpoint_every}'))
            run = ws.fresh(name + "-run")
            outcome = train(config, run)
            if outcome[0] != "clear":
                return outcome
            if not any(w in outcome[1] for w in ("diverged", "is nan", "is inf")):
                return "silent", f"refused for another reason: {outcome[1]}"
            kept = re.search(r"step (\d+)\)", outcome[1])
            if kept and not (run / "checkpoint.npz").is_file():
                return "loss", "the checkpoint it names is gone"
            return outcome
        return probe
    yield "diverge-lr-1e6", diverging("div-1e6", "1e6")
    yield "diverge-lr-1e4-checkpoint-each-step", diverging("div-1e4", "1e4", "1")
    yield "diverge-lr-1e3", diverging("div-1e3", "1e3")

    def diverge_then_corrected():
        run = ws.fresh("div-retry-run")
        bad = ws.config_with("div-retry", lambda s: s.replace('"learning_rate": 1e-2', '"learning_rate": 1e6'))
        rsmp("train", "--config", bad, "--run-dir", run, "--no-progress")
        return _retry_succeeds(("train", "--config", ws.config, "--run-dir", run, "--no-progress"), run, ws.run)
    yield "diverge-then-corrected-config", diverge_then_corrected

    # ---- a failed start leaves nothing that blocks the corrected retry
    def failed_then(first, retry, out, reference):
        """first() runs the failing start (argv, or a callable doing it), then the corrected retry."""
        def probe():
            argv = first()
            if argv is not None:
                rsmp(*argv)
            return _retry_succeeds(retry(), out, reference)
        return probe
    b1 = ws.fresh("fs-build-source")
    yield "failed-start-build-bad-source", failed_then(lambda: ws.build_args(b1, "--source", ws.fresh("no-such-source")),
                                                       lambda: ws.build_args(b1), b1, ws.data)
    b2 = ws.fresh("fs-build-text")
    def text_source():
        source = ws.fresh("fs-text-source")
        source.mkdir(exist_ok=True)
        (source / "train_000000.mcap").write_text("not mcap")
        return ws.build_args(b2, "--source", source)
    yield "failed-start-build-text-source", failed_then(text_source, lambda: ws.build_args(b2), b2, ws.data)
    b3 = ws.fresh("fs-build-memory")
    yield "failed-start-build-workers-memory", failed_then(lambda: (*ws.build_args(b3), "--workers", 10 ** 4),
                                                           lambda: ws.build_args(b3), b3, ws.data)
    r1 = ws.fresh("fs-train-batch")
    yield "failed-start-train-batch-too-large", failed_then(
        lambda: ("train", "--config", ws.config_with("fs-b64", lambda s: s.replace('"batch_size": 2', '"batch_size": 64')),
                 "--run-dir", r1, "--no-progress"),
        lambda: ("train", "--config", ws.config, "--run-dir", r1, "--no-progress"), r1, ws.run)
    r2 = ws.fresh("fs-train-width")
    yield "failed-start-train-model-too-large", failed_then(
        lambda: ("train", "--config", ws.config_with("fs-w64", lambda s: s.replace(
            '"model": {"name": "tiny"}', '"model": {"name": "l2m_unet", "num_classes": 27, "width": 64}')),
                 "--run-dir", r2, "--no-progress"),
        lambda: ("train", "--config", ws.config, "--run-dir", r2, "--no-progress"), r2, ws.run)
    r3 = ws.fresh("fs-train-size-limit")
    def size_limited_first_train():
        with file_size_limit(2000):  # config.json is written, the log and checkpoint are not
            rsmp("train", "--config", ws.config_with("fs-lim", lambda s: s.replace('"seed": 0', '"seed": 1')),
                 "--run-dir", r3, "--no-progress")
    yield "failed-start-train-config-written-then-limit", failed_then(
        size_limited_first_train, lambda: ("train", "--config", ws.config, "--run-dir", r3, "--no-progress"), r3, ws.run)
    s1 = ws.fresh("fs-sim")
    def sim_limited():
        with file_size_limit(600):  # simulate.json is written, no episode
            assert rsmp(*sim(s1, steps=3))[0] == 1 and (s1 / "simulate.json").is_file()
    reference_sim = ws.fresh("fs-sim-reference")
    yield "failed-start-simulate-limit-then-other-steps", failed_then(
        sim_limited, lambda: sim(s1), s1, lambda: (rsmp(*sim(reference_sim)), tree(reference_sim))[1])

    def eval_empty_split():
        data = ws.fresh("empty-split-data")
        shutil.copytree(ws.data, data)
        manifest = json.loads((data / "manifest.json").read_text())
        manifest["splits"]["test"].update(shards=[], num_maps=0)
        (data / "manifest.json").write_text(json.dumps(manifest))
        run = ws.fresh("empty-split-run")
        config = ws.config_with("empty-split", lambda s: s.replace(repr(str(ws.data)), repr(str(data))))
        assert rsmp("train", "--config", config, "--run-dir", run, "--no-progress")[0] == 0
        return expect_error("eval", "--run-dir", run, check=lambda: not (run / "metrics-test.json").exists(),
                            want="no maps")
    yield "eval-split-with-0-maps", eval_empty_split

    # ---- temporaries of killed writers: deleted by the next holder of the folder's lock, a live writer's kept
    def stale(name, folder_of, argv_of, live=False):
        def probe():
            folder = folder_of()
            pid = os.getpid() if live else dead_pid()
            tmp = folder / f".x.npz.tmp{pid}"
            folder.mkdir(parents=True, exist_ok=True)
            tmp.write_bytes(b"half")
            code, err, tb = rsmp(*argv_of())
            if tb:
                return "traceback", tb
            if live:
                return ("handled", "a live writer's temporary kept") if tmp.exists() else ("loss", "a live writer's temporary deleted")
            return ("silent", "left forever") if tmp.exists() else ("handled", f"removed (exit {code})")
        return probe
    bs = ws.fresh("tmp-build")
    yield "temporary-in-dataset-split-folder", stale("t1", lambda: (shutil.copytree(ws.data, bs), bs / "train")[1],
                                                     lambda: ws.build_args(bs))
    yield "temporary-in-dataset-root", stale("t2", lambda: ws.fresh("tmp-build2"), lambda: ws.build_args(ws.fresh("tmp-build2")))
    ss = ws.fresh("tmp-sim")
    yield "temporary-in-episode-folder", stale("t3", lambda: ss, lambda: sim(ss))
    sa = ws.fresh("tmp-acc")
    yield "temporary-in-accumulate-folder", stale("t4", lambda: sa, lambda: ("accumulate", ws.rec, "--out", sa))
    sl = ws.fresh("tmp-live")
    yield "temporary-of-a-live-writer-kept", stale("t5", lambda: sl, lambda: sim(sl), live=True)

    # ---- multi-host options, and the rest of the cases
    for name, extra, want in (("num-processes-alone", ("--num-processes", 2), "--coordinator"),
                              ("process-id-alone", ("--process-id", 0), "--coordinator"),
                              ("coordinator-alone", ("--coordinator", "localhost:1234"), "--num-processes"),
                              ("process-id-out-of-range", ("--coordinator", "h:1", "--num-processes", 2, "--process-id", 5), "--process-id"),
                              ("num-processes-0", ("--coordinator", "h:1", "--num-processes", 0, "--process-id", 0), "--num-processes")):
        yield f"multi-host-{name}", lambda e=extra, w=want: expect_error(
            "train", "--config", ws.config, "--run-dir", ws.fresh("mh-" + w), "--no-progress", *e, want=w)


def write_topology(path: Path) -> Path:
    assert rsmp("nav", "topology", "--config", "experiments/nav.py:smoke", "--out", path)[0] == 0
    return path


def _npy_bytes(array) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def _simulate_preview_onto_episode(ws):
    out = ws.fresh("oi-sim")
    assert rsmp(*sim(out))[0] == 0
    same = unchanged(out / "val_000000.mcap")
    outcome = expect_error(*sim(out), "--preview", out / "val_000000.mcap", want="is the input")
    return outcome if same() else ("loss", "the episode was overwritten by its preview")


def _build_into_source(ws):
    source = ws.fresh("oi-source")
    assert rsmp(*sim(source))[0] == 0
    same = unchanged(*source.glob("*.mcap"))
    outcome = expect_error(*ws.build_args(source, "--source", source), want="--source")
    return outcome if same() else ("loss", "an episode was changed")


def _eval_md_folder(ws):
    run = ws.copy_run("fw-eval")
    (run / "metrics-test.md").mkdir()
    return expect_error("eval", "--run-dir", run, check=lambda: not (run / "metrics-test.json").is_file())


def _full_log(ws):
    """Only the log's append fails (a stream: the OSError names no file)."""
    import builtins
    import errno

    real_open = builtins.open

    class Full(io.StringIO):
        def write(self, text):
            raise OSError(errno.ENOSPC, "No space left on device")

    def open_(file, mode="r", *args, **kwargs):
        return Full() if "a" in mode and str(file).endswith("log.jsonl") else real_open(file, mode, *args, **kwargs)

    builtins.open = open_
    try:
        outcome = expect_error("train", "--config", ws.config, "--run-dir", ws.fresh("df-log-run"), "--no-progress",
                               code_due=1, want="log.jsonl")
    finally:
        builtins.open = real_open
    return outcome


def _retry_succeeds(argv, out, reference) -> tuple:
    code, err, tb = rsmp(*argv)
    if tb or code:
        return ("traceback", tb) if tb else ("silent", f"the corrected retry was refused: {err.strip()[-120:]}")
    want = reference() if callable(reference) else tree(reference)
    diff = differing(tree(out), want, ignore=("log.jsonl",))
    return ("loss", diff) if diff else ("handled", "the corrected retry ran and equals a clean run")


def current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="", help="run the probes whose name contains this")
    parser.add_argument("--skip", default="", help="skip the probes whose name contains one of these (comma-separated; "
                                                   "e.g. 'outlier,memory' on old code, which asks for 43 GB and more)")
    args = parser.parse_args()
    counts = {}
    with tempfile.TemporaryDirectory(prefix="rsmp-probes-") as tmp:
        ws = Workspace(Path(tmp))
        for name, probe in itertools.chain(probes(ws), more_probes(ws), part_two_probes(ws)):
            if args.only not in name or any(skip in name for skip in args.skip.split(",") if skip):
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
