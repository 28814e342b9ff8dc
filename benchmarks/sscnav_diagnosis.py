"""Why SSCNav does not train within the cpu budget: per-stage gradient norms, how far each stage's
weights move, the training loss and the class histogram of the predictions on val, for SSCNav as
the cpu protocol trains it and for SSCNav's own recipe and its remedies (issue 32).

    .venv/bin/python benchmarks/sscnav_diagnosis.py [--maps 400] [--val-maps 128] [--data data/maps/cpu]
        [--variants faithful,zero_init,recipe,...] [--out experiments/results/sscnav]

Each setup starts from the same key and trains on the first `--maps` maps of the cpu train split
(its own batch size, so --maps / batch size steps, in the batch order of `rsmp train` for seed 0), then is scored on the first
`--val-maps` maps of the val split (in order). All setups share one model (width 0.25, probability input) and one compiled gradient per
batch size: the recipe's one-hot input is computed from the batch before the network
(rsmp_jax.models.sscnav.one_hot_unknown, what `input_encoding: one_hot_unknown` does inside apply)
and each init is a transform of the same PyTorch-default params. Writes diagnosis.md and
diagnosis.json under --out (rewritten whole; a setup's numbers do not depend on which others run).
"""

import argparse
import json
import os
import platform
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from rsmp_jax.classes import FREE_SPACE, NAMES, VOID
from rsmp_jax.data.dataset import open_split
from rsmp_jax.eval.metrics import confusion_matrix, scores
from rsmp_jax.files import write_text
from rsmp_jax.models import build_model
from rsmp_jax.models.sscnav import RESIDUAL_BN_INITS, one_hot_unknown, sscnav_network
from rsmp_jax.train.optim import adam, apply_updates, from_train_config, poly_decay, product
from rsmp_jax.train.step import global_norm

WIDTH, CPU_EPOCHS = 0.25, 6
PROTOCOL_OPT = {"batch_size": 8, "learning_rate": 2e-3}                      # the cpu protocol's
RECIPE_OPT = {"batch_size": 4, "learning_rate": 1e-3, "weight_decay": 1e-6, "poly_power": 0.9}  # SSCNav's
WARMUP_STEPS = 50

# setup -> (input, init, optimiser settings, warm-up steps)
SETUPS = {
    "faithful": ("probabilities", "pytorch", PROTOCOL_OPT, 0),      # the `sscnav` row
    "zero_init": ("probabilities", "zero", PROTOCOL_OPT, 0),        # the `sscnav_zero_init` row
    "recipe": ("one_hot_unknown", "pytorch", RECIPE_OPT, 0),        # SSCNav's input, optimiser, batch
    "recipe_warmup": ("one_hot_unknown", "pytorch", RECIPE_OPT, WARMUP_STEPS),
    "recipe_normal_init": ("one_hot_unknown", "normal", RECIPE_OPT, 0),  # train_cmplt.py's weights_init
    "recipe_zero_init": ("one_hot_unknown", "zero", RECIPE_OPT, 0),
}
LOGGED_STEPS = (1, 2, 5, 10, 20, 50, 100, 200, 400, 800)


def init_params(params, kind: str, key):
    """PyTorch's defaults ("pytorch"); every block's bn3 scale 0 ("zero", residual_bn_init "zero");
    or SSCNav's train_cmplt.py weights_init ("normal": every conv weight and BN scale N(0, 0.02), BN
    shift 0; that script defines it but never applies it to the completion net)."""
    if kind == "pytorch":
        return params
    if kind == "zero":
        zero = RESIDUAL_BN_INITS["zero"]
        return jax.tree_util.tree_map_with_path(
            lambda path, p: p * zero if _names(path)[-2:] == ("bn3", "scale") else p, params)
    leaves, tree = jax.tree_util.tree_flatten_with_path(params)
    keys = jax.random.split(key, len(leaves))

    def draw(path, p, k):
        last = _names(path)[-1]
        if last in ("w", "scale"):
            return 0.02 * jax.random.normal(k, p.shape, p.dtype)
        return jnp.zeros_like(p) if last == "bias" else p

    return jax.tree.unflatten(tree, [draw(path, p, k) for (path, p), k in zip(leaves, keys)])


def _names(path) -> tuple:
    return tuple(str(getattr(part, "key", part)) for part in path)


def make_optimizer(settings: dict, warmup: int, steps_per_epoch: int):
    opt = from_train_config({**settings, "epochs": CPU_EPOCHS}, steps_per_epoch)
    if not warmup:
        return opt
    poly = poly_decay(1.0, CPU_EPOCHS * steps_per_epoch, settings["poly_power"])
    ramp = lambda count: jnp.minimum(1.0, (count.astype(jnp.float32) + 1) / warmup)
    return adam(lambda count: settings["learning_rate"] * product(poly, ramp)(count),
                weight_decay=settings["weight_decay"])


def stage_norms(tree) -> dict:
    return {stage: global_norm(sub) for stage, sub in tree.items() if jax.tree.leaves(sub)}


def run_setup(name, model, grad_fn, forward, train, val, maps, val_maps, key):
    encoding, init_kind, settings, warmup = SETUPS[name]
    batch_size = settings["batch_size"]
    steps = maps // batch_size
    encode = (lambda m: one_hot_unknown(jnp.asarray(m), VOID)) if encoding == "one_hot_unknown" else jnp.asarray
    params, state = model.init(key, (64, 64, 27))
    params = init_params(params, init_kind, jax.random.fold_in(key, 1))
    start = params
    opt = make_optimizer(settings, warmup, train.num_maps // batch_size)
    opt_state = opt.init(params)
    update = jax.jit(lambda g, s, p: (lambda u, s2: (apply_updates(p, u), s2))(*opt.update(g, s, p)))
    losses, grads_at, moved_at = [], {}, {}
    t0 = time.perf_counter()
    for step, batch in enumerate(train.batches(batch_size, seed=0, epoch=0), start=1):
        batch = {"map": encode(batch["map"]), "labels": jnp.asarray(batch["labels"])}
        loss, state, grads = grad_fn(params, state, batch)
        params, opt_state = update(grads, opt_state, params)
        losses.append(float(loss))
        if step in LOGGED_STEPS or step == steps:
            grads_at[step] = {k: float(v) for k, v in stage_norms(grads).items()}
            moved_at[step] = {k: float(v) for k, v in stage_norms(jax.tree.map(lambda a, b: a - b, params, start)).items()}
        if step == steps:
            break
    train_s = time.perf_counter() - t0
    confusion = [np.zeros((27, 27), np.int64) for _ in range(2)]
    for _, batch in zip(range(-(-val_maps // 32)), val.batches(32, seed=0, epoch=0, shuffle=False, drop_last=False)):
        pred = np.asarray(forward(params, state, encode(batch["map"])))
        labels, unobserved = np.asarray(batch["labels"]), ~np.asarray(batch["observed"])
        for i, mask in enumerate((np.ones_like(unobserved), unobserved)):
            confusion[i] += np.asarray(confusion_matrix(pred, labels, mask, 27), np.int64)
    all_scores, unobserved_scores = scores(confusion[0]), scores(confusion[1])
    predicted = confusion[0].sum(0) / confusion[0].sum()
    return {"setup": name, "input": encoding, "init": init_kind, "warmup": warmup, **settings, "steps": steps,
            "maps": steps * batch_size, "train_s": train_s, "loss": losses, "grad_norm": grads_at,
            "moved": moved_at, "start_norm": {k: float(v) for k, v in stage_norms(start).items()},
            "val_mIoU_all": all_scores["mIoU"], "val_mIoU_unobserved": unobserved_scores["mIoU"],
            "predicted_fraction": predicted.tolist(), "truth_fraction": (confusion[0].sum(1) / confusion[0].sum()).tolist()}


def report(results: list, machine: str, command: str) -> str:
    stages = [stage for stage, _ in sscnav_network(27) if stage in results[0]["start_norm"]]  # input to output
    lines = ["# SSCNav: why it does not train within the cpu budget (issue 32)", "",
             f"Command: `{command}`", f"Machine: {machine}", "",
             "## Gradient norm per stage (L2 over the stage's parameters) along the run", "",
             "| setup | step | " + " | ".join(stages) + " |", "|---|---:|" + "---:|" * len(stages)]
    for r in results:
        for step in sorted(r["grad_norm"]):
            if step not in (1, 10, 50) and step != max(r["grad_norm"]):
                continue
            g = r["grad_norm"][step]
            lines.append(f"| {r['setup']} | {step} | " + " | ".join(f"{g[s]:.3g}" for s in stages) + " |")
    lines += ["", "## How far each stage moved: norm of (params - init) / norm of init, at the last step", "",
              "| setup | " + " | ".join(stages) + " |", "|---|" + "---:|" * len(stages)]
    for r in results:
        m, last = r["moved"], max(r["moved"], key=int)
        lines.append(f"| {r['setup']} | " + " | ".join(
            f"{m[last][s] / max(r['start_norm'][s], 1e-12):.3g}" for s in stages) + " |")
    lines += ["", "## Training loss (cross-entropy ignoring void; mean over windows of steps) and val", "",
              "| setup | input | init | opt | maps | loss, steps 1-10 | loss by quarter of the run | loss, last 10 steps "
              "| val mIoU all | val mIoU unobs. | predicted free space | predicted void | train s |",
              "|---|---|---|---|---:|---:|---|---:|---:|---:|---:|---:|---:|"]
    for r in results:
        loss = r["loss"]
        opt = f"lr {r['learning_rate']:g}, B {r['batch_size']}" + (", wd, poly" if "poly_power" in r else "") + \
            (f", warm-up {r['warmup']}" if r["warmup"] else "")
        quarters = " / ".join(f"{np.mean(q):.3f}" for q in np.array_split(loss, 4))
        lines.append(f"| {r['setup']} | {r['input']} | {r['init']} | {opt} | {r['maps']} | {np.mean(loss[:10]):.3f} | "
                     f"{quarters} | {np.mean(loss[-10:]):.3f} | "
                     f"{100 * r['val_mIoU_all']:.2f} | {100 * r['val_mIoU_unobserved']:.2f} | "
                     f"{100 * r['predicted_fraction'][FREE_SPACE]:.1f} % | {100 * r['predicted_fraction'][VOID]:.1f} % | "
                     f"{r['train_s']:.0f} |")
    lines += ["", "## Class histogram of the predictions on val (% of cells; classes with >= 0.5 % predicted or true)", ""]
    shown = [c for c in range(27) if max([results[0]["truth_fraction"][c]] + [r["predicted_fraction"][c] for r in results]) >= 0.005]
    lines += ["| class | truth | " + " | ".join(r["setup"] for r in results) + " |", "|---|---:|" + "---:|" * len(results)]
    for c in shown:
        lines.append(f"| {NAMES[c]} | {100 * results[0]['truth_fraction'][c]:.1f} | " +
                     " | ".join(f"{100 * r['predicted_fraction'][c]:.1f}" for r in results) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="data/maps/cpu")
    parser.add_argument("--maps", type=int, default=400, help="training maps per setup")
    parser.add_argument("--val-maps", type=int, default=128, help="val maps scored (a multiple of 32)")
    parser.add_argument("--variants", default=",".join(SETUPS))
    parser.add_argument("--out", default="experiments/results/sscnav")
    args = parser.parse_args()
    names = [v for v in args.variants.split(",") if v]
    unknown = [v for v in names if v not in SETUPS]
    if unknown:
        parser.error(f"--variants: unknown {', '.join(unknown)} (known: {', '.join(SETUPS)})")
    train, val = open_split(args.data, "train"), open_split(args.data, "val")
    model = build_model({"name": "sscnav", "width": WIDTH, "num_classes": 27})

    def grad(params, state, batch):
        (loss, (new_state, _)), grads = jax.value_and_grad(
            lambda p: model.loss(p, state, batch, train=True), has_aux=True)(params)
        return loss, new_state, grads

    grad_fn = jax.jit(grad)  # one compile per batch size
    forward = jax.jit(lambda p, s, m: jnp.argmax(model.apply(p, s, m, train=False)[0], -1))
    results, out = [], Path(args.out)
    for name in names:
        results.append(run_setup(name, model, grad_fn, forward, train, val, args.maps, args.val_maps,
                                 jax.random.PRNGKey(0)))
        r = results[-1]
        print(f"{name}: loss {np.mean(r['loss'][:10]):.3f} -> {np.mean(r['loss'][-10:]):.3f}, val mIoU "
              f"{100 * r['val_mIoU_all']:.2f} / {100 * r['val_mIoU_unobserved']:.2f}, {r['train_s']:.0f} s", flush=True)
        machine = (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load average "
                   f"{os.getloadavg()[0]:.1f} after the last setup, XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}")
        command = (f"benchmarks/sscnav_diagnosis.py --maps {args.maps} --val-maps {args.val_maps} "
                   f"--variants {','.join(names)}")
        out.mkdir(parents=True, exist_ok=True)
        write_text(out / "diagnosis.md", report(results, machine, command))
        write_text(out / "diagnosis.json", json.dumps({"command": command, "machine": machine, "results": results},
                                                      indent=1))


if __name__ == "__main__":
    main()
