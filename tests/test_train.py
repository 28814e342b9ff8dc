"""The training loop with a tiny jax.numpy model and in-memory data that honour the model and dataset
contracts: overfitting, bit-for-bit resume, NaN stop, bad input. (test_sharding.py imports the doubles.)"""

import json
import sys
import types
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rsmp_jax.errors import UserError
from rsmp_jax.train import rundir
from rsmp_jax.train.checkpoint import load_checkpoint, named_leaves
from rsmp_jax.train.config import check_config
from rsmp_jax.train.loop import check_map_shape, fit

NUM_CLASSES, SIZE, HIDDEN = 27, 8, 8


class TinyModel(NamedTuple):  # the fields of rsmp_jax.models.Model
    name: str
    config: dict
    trainable: bool
    init: Callable
    apply: Callable
    loss: Callable


def tiny_model(hidden: int = HIDDEN) -> TinyModel:
    """3x3 conv (no bias: the centring cancels it) -> centring by a batch-norm-like running mean
    (state) -> ReLU -> 1x1 head."""

    def init(key, input_shape):
        k1, k2 = jax.random.split(key)
        c = input_shape[-1]
        params = {"conv": {"w": jax.random.normal(k1, (3, 3, c, hidden)) / np.sqrt(9 * c)},
                  "head": {"w": jax.random.normal(k2, (hidden, NUM_CLASSES)) / np.sqrt(hidden),
                           "b": jnp.zeros(NUM_CLASSES)}}
        return params, {"norm": {"mean": jnp.zeros(hidden)}}

    def apply(params, state, maps, *, train):
        x = jax.lax.conv_general_dilated(maps, params["conv"]["w"], (1, 1), "SAME",
                                         dimension_numbers=("NHWC", "HWIO", "NHWC"))
        mean = x.mean(axis=(0, 1, 2)) if train else state["norm"]["mean"]
        new_state = {"norm": {"mean": 0.9 * state["norm"]["mean"] + 0.1 * mean}} if train else state
        logits = jax.nn.relu(x - mean) @ params["head"]["w"] + params["head"]["b"]
        return logits, new_state, {}

    def loss(params, state, batch, *, train):
        logits, new_state, _ = apply(params, state, batch["map"], train=train)
        logp = jax.nn.log_softmax(logits)
        ce = -jnp.take_along_axis(logp, batch["labels"][..., None], axis=-1).mean()
        return ce, (new_state, {"ce": ce})

    return TinyModel("tiny", {"name": "tiny", "hidden": hidden}, True, init, apply, loss)


class ArraySplit:
    """In-memory MapSplit: batches deterministic in (seed, epoch)."""

    def __init__(self, maps, labels, observed):
        self.maps, self.labels, self.observed = maps, labels, observed
        self.num_maps, self.map_shape, self.manifest = len(maps), maps.shape[1:], {}

    def batches(self, batch_size, seed, epoch, shuffle=True, drop_last=True):
        order = np.random.default_rng([seed, epoch]).permutation(self.num_maps) if shuffle else np.arange(self.num_maps)
        stop = self.num_maps - self.num_maps % batch_size if drop_last else self.num_maps
        for i in range(0, stop, batch_size):
            idx = order[i:i + batch_size]
            yield {"map": self.maps[idx], "labels": self.labels[idx], "observed": self.observed[idx]}


def make_split(num_maps: int, seed: int = 0) -> ArraySplit:
    """Random partial maps whose labels are the argmax of the map (learnable from the input)."""
    rng = np.random.default_rng(seed)
    maps = rng.dirichlet(np.full(NUM_CLASSES, 0.3), size=(num_maps, SIZE, SIZE)).astype(np.float32)
    observed = rng.random((num_maps, SIZE, SIZE)) < 0.5
    return ArraySplit(maps, maps.argmax(-1).astype(np.int32), observed)


def make_config(**train) -> dict:
    config = {"name": "test.py:tiny", "protocol": "test", "variant": "tiny", "model": {"name": "tiny"},
              "data": {"root": "unused", "map_shape": [SIZE, SIZE, NUM_CLASSES], "train_split": "train",
                       "eval_split": "test"},
              "train": {"batch_size": 4, "epochs": 2, "learning_rate": 1e-2, "seed": 0,
                        "checkpoint_every": 2, "log_every": 1, "eval_batch_size": 4}}
    config["train"].update(train)
    check_config(config, "test")
    return config


class Interrupted(Exception):
    pass


class InterruptingSplit(ArraySplit):
    """Raises after handing out `after` batches in total, like a killed run."""

    def __init__(self, split, after):
        super().__init__(split.maps, split.labels, split.observed)
        self.left = after

    def batches(self, *args, **kwargs):
        for batch in super().batches(*args, **kwargs):
            if self.left == 0:
                raise Interrupted
            self.left -= 1
            yield batch


def read_state(run_dir, model, split):
    from rsmp_jax.train.optim import adam
    from rsmp_jax.train.step import init_train_state

    like = init_train_state(model, adam(1e-2), jax.random.PRNGKey(0), split.map_shape)
    return load_checkpoint(run_dir / rundir.CHECKPOINT, like)


def test_tiny_model_overfits_a_tiny_batch(tmp_path):
    from rsmp_jax.eval.evaluator import Evaluator

    split, model = make_split(4), tiny_model()
    config = make_config(epochs=80, checkpoint_every=80, log_every=10, learning_rate=3e-2)
    summary = fit(config, tmp_path / "run", model, split, progress=False)
    log = rundir.read_log(tmp_path / "run")
    assert summary["step"] == 80 and [r["step"] for r in log] == list(range(10, 81, 10))
    assert log[-1]["loss"] < 0.25 * log[0]["loss"], [r["loss"] for r in log]
    (train_state, meta) = read_state(tmp_path / "run", model, split)
    assert meta["step"] == int(train_state["step"]) == 80
    result = Evaluator(split, model, batch_size=3).run(train_state["params"], train_state["state"])
    assert result["all"]["pixel_acc"] > 0.9


def test_resume_continues_bit_for_bit(tmp_path):
    split, model = make_split(12), tiny_model()
    config = make_config(epochs=2, checkpoint_every=2)  # 3 steps an epoch, 6 in all
    fit(config, tmp_path / "straight", model, split, progress=False)
    with pytest.raises(Interrupted):  # dies during step 5, after the checkpoint of step 4 (mid-epoch 1)
        fit(config, tmp_path / "resumed", model, InterruptingSplit(split, after=4), progress=False)
    assert read_state(tmp_path / "resumed", model, split)[1]["step"] == 4
    fit(config, tmp_path / "resumed", model, split, progress=False)
    a, _ = read_state(tmp_path / "straight", model, split)
    b, _ = read_state(tmp_path / "resumed", model, split)
    for (name, x), y in zip(named_leaves(a).items(), named_leaves(b).values()):
        np.testing.assert_array_equal(x, y, err_msg=name)
    strip = lambda log: [{k: v for k, v in r.items() if k not in ("time", "maps_per_s", "first_step_s")} for r in log]
    assert strip(rundir.read_log(tmp_path / "resumed")) == strip(rundir.read_log(tmp_path / "straight"))
    # a finished run is not trained again
    assert fit(config, tmp_path / "resumed", model, split, progress=False)["step"] == 6


class SignallingSplit(ArraySplit):
    """Sends this process `signal_number` while handing out batch number `at` (counted over all epochs)."""

    def __init__(self, split, at, signal_number):
        super().__init__(split.maps, split.labels, split.observed)
        self.left, self.signal_number = at, signal_number

    def batches(self, *args, **kwargs):
        import os

        for batch in super().batches(*args, **kwargs):
            self.left -= 1
            if self.left == 0:
                os.kill(os.getpid(), self.signal_number)
            yield batch


def test_a_stopped_run_checkpoints_its_steps_and_resumes_bit_for_bit(tmp_path):
    """SIGINT, SIGTERM or the time cap: the step in flight finishes, then a checkpoint and a log record."""
    import signal

    split, model = make_split(12), tiny_model()
    config = make_config(epochs=2, checkpoint_every=100)  # 6 steps; no checkpoint before the end
    handler = signal.getsignal(signal.SIGINT)
    for stop, at in (("SIGINT", 5), ("SIGTERM", 2), ("time cap", 1)):  # the cap is checked after each step
        data = split if stop == "time cap" else SignallingSplit(split, at, getattr(signal, stop))
        summary = fit(config, tmp_path / stop, model, data, progress=False, max_seconds=0 if stop == "time cap" else None)
        assert signal.getsignal(signal.SIGINT) is handler  # handlers restored
        assert summary["stopped"] == stop and summary["step"] == at
        assert read_state(tmp_path / stop, model, split)[1]["step"] == at
        assert rundir.read_log(tmp_path / stop)[-1]["step"] == at
    fit(config, tmp_path / "straight", model, split, progress=False)
    assert fit(config, tmp_path / "SIGINT", model, split, progress=False)["step"] == 6
    a, _ = read_state(tmp_path / "straight", model, split)
    b, _ = read_state(tmp_path / "SIGINT", model, split)
    for (name, x), y in zip(named_leaves(a).items(), named_leaves(b).values()):
        np.testing.assert_array_equal(x, y, err_msg=name)


def test_nan_stops_naming_the_step_and_keeps_the_last_good_checkpoint(tmp_path):
    split, model = make_split(12), tiny_model()
    # metrics are fetched only at log steps and before checkpoints: step 3's NaN is found at step 4
    config = make_config(epochs=2, checkpoint_every=2, log_every=6, seed=3)
    poisoned = ArraySplit(split.maps.copy(), split.labels, split.observed)
    third_batch = np.random.default_rng([3, 0]).permutation(12)[8:]  # ArraySplit's order
    poisoned.maps[third_batch[0], 0, 0, 0] = np.nan
    with pytest.raises(UserError, match=r"is nan at step 3 .*last good checkpoint kept.*step 2"):
        fit(config, tmp_path / "run", model, poisoned, progress=False)
    assert read_state(tmp_path / "run", model, split)[1]["step"] == 2


def test_bad_input_is_one_clear_error(tmp_path):
    config = make_config()
    with pytest.raises(UserError, match="unknown config key 'train.lr'"):
        check_config({**config, "train": {**config["train"], "lr": 1.0}}, "x.py")
    with pytest.raises(UserError, match="misses key 'data'"):
        check_config({k: v for k, v in config.items() if k != "data"}, "x.py")
    split, model = make_split(4), tiny_model()
    rundir.claim(tmp_path / "run", config)
    (tmp_path / "run" / "metrics-test.json").write_text("{}")  # made under the config: binds it
    with pytest.raises(UserError, match=r"run directory of a different config .*train.epochs: 2 here, 3"):
        fit(make_config(epochs=3), tmp_path / "run", model, split, progress=False)
    wrong_classes = ArraySplit(split.maps[..., :20], split.labels, split.observed)
    with pytest.raises(UserError, match="maps have 20 classes, the config expects 27"):
        check_map_shape(wrong_classes, config, "data/x")
    wrong_size = ArraySplit(split.maps[:, :4, :4], split.labels, split.observed)
    with pytest.raises(UserError, match="maps are 4x4, the config expects 8x8"):
        check_map_shape(wrong_size, config, "data/x")
    # a checkpoint of a different model (another width) in the run dir
    fit(make_config(epochs=1, checkpoint_every=1), tmp_path / "wide", tiny_model(hidden=4), split, progress=False)
    with pytest.raises(UserError, match="checkpoint of a different model"):
        fit(make_config(epochs=1, checkpoint_every=1), tmp_path / "wide", model, split, progress=False)
    # same shapes, another model config (a checkpoint copied between run directories)
    fit(make_config(epochs=1, checkpoint_every=1), tmp_path / "one", model, split, progress=False)
    other = make_config(epochs=1, checkpoint_every=1)
    other["model"] = {"name": "tiny", "lambda": 0.7}
    rundir.claim(tmp_path / "two", other)
    (tmp_path / "two" / rundir.CHECKPOINT).write_bytes((tmp_path / "one" / rundir.CHECKPOINT).read_bytes())
    with pytest.raises(UserError, match=r"checkpoint of a different model \(\{'name': 'tiny'\}"):
        fit(other, tmp_path / "two", model, split, progress=False)
    with pytest.raises(UserError, match="not a multiple of the 1 devices|fewer than one batch"):
        fit(make_config(batch_size=8), tmp_path / "small", model, split, progress=False)


def test_config_files_load_as_plain_data():
    from rsmp_jax.train.config import load_config

    config = load_config("experiments/cpu.py:m5_lambda0.7")
    assert config["model"]["name"] == "m5" and config["model"]["lambda"] == 0.7
    assert json.loads(json.dumps(config)) == config
    paper = load_config("experiments/paper.py:m0")["train"]
    assert (paper["learning_rate"], paper["batch_size"], paper["epochs"]) == (2e-4, 8, 50)
    budget = load_config("experiments/cpu_budget.py:m5-e1-d0.7-l1e-3-w0.5-pcpu_houses")
    assert (budget["model"]["width"], budget["data"]["root"], budget["data"]["eval_split"]) == (0.5, "data/maps/cpu_houses", "val")
    assert (budget["train"]["epochs"], budget["train"]["lr_decay_per_epoch"], budget["train"]["learning_rate"]) == (1, 0.7, 1e-3)
    with pytest.raises(UserError, match="VARIANT-eEPOCHS"):
        load_config("experiments/cpu_budget.py:m0-e6-x2")
    with pytest.raises(UserError, match="unknown variant 'm9'"):
        load_config("experiments/cpu.py:m9")
    with pytest.raises(UserError, match="no such config file"):
        load_config("experiments/nope.py:m5")


def test_configs_in_two_folders_each_use_their_own_sibling_module(tmp_path):
    """Two experiments folders, each with a `shared.py` beside its config: loaded one after the other
    in one process, each config sees its own (a cached sibling would silently give the first's)."""
    from rsmp_jax.configs import load_config

    for name in ("one", "two"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "shared.py").write_text(f"VALUE = {name!r}\n")
        (tmp_path / name / "exp.py").write_text("from shared import VALUE\n\ndef get_config(arg):\n    return {'v': VALUE}\n")
    assert [load_config(tmp_path / name / "exp.py")["v"] for name in ("one", "two", "one")] == ["one", "two", "one"]
    assert "shared" not in sys.modules
    elsewhere = types.ModuleType("shared")  # a module of that name imported from another folder
    elsewhere.VALUE = "elsewhere"
    sys.modules["shared"] = elsewhere
    try:
        assert load_config(tmp_path / "two" / "exp.py")["v"] == "two" and sys.modules["shared"] is elsewhere
    finally:
        del sys.modules["shared"]


def test_cli_reports_bad_input_in_one_line(tmp_path, monkeypatch, capsys):
    from rsmp_jax import cli
    from rsmp_jax.train.loop import build_model, train

    monkeypatch.setattr(cli, "COMMAND_MODULES", ("rsmp_jax.eval.commands",))
    assert cli.main(["eval", "--run-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a run directory" in err
    with pytest.raises(UserError, match="unknown name 'm9'"):
        build_model({"model": {"name": "m9"}})
    with pytest.raises(UserError, match="unknown key"):
        build_model({"model": {"name": "m5", "widht": 1.0}})
    config = make_config()
    config["model"] = {"name": "m0", "width": 0.125}
    config["data"]["root"] = str(tmp_path / "nowhere")
    with pytest.raises(UserError, match=r"nowhere: no finished dataset \(no manifest.json\); make it with `rsmp build-dataset --protocol P"):
        train(config, tmp_path / "run", progress=False)
    config["data"]["root"] = str(tmp_path / "smoke")  # the folder's name is a dataset protocol
    with pytest.raises(UserError, match=f"--protocol smoke --out {tmp_path / 'smoke'} --workers 2`"):
        train(config, tmp_path / "run2", progress=False)
