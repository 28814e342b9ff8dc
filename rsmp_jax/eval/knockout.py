"""Which relationship modules does a trained model use? Score it with modules switched off.

    result = knockout(source, "val")   # {"rows": [{"name", "blocks", "modules", "all", "unobserved"}, ...]}

A module (SeGRM "semantic" or SpGRM "spatial") is switched off at a block by zeroing its Theta:
Z = ReLU(softmax(A) LN(X) Theta) is then exactly 0, so the layer's sum loses that branch and keeps
the rest (X + Z_other for the paper's body). Nothing is retrained: the rows say how much of the
trained model's score flows through each module, not what a model trained without it would score
(that is Table 1). Rows: every module on; each module off at every block; both off; then each module
off at one block at a time, in the network's order.
"""

import jax.numpy as jnp

from rsmp_jax.errors import UserError
from rsmp_jax.eval.evaluator import SUBSETS, Evaluator
from rsmp_jax.eval.report import fmt
from rsmp_jax.eval.shipped import load_model
from rsmp_jax.nn.unet import DECODER_BLOCKS, ENCODER_BLOCKS
from rsmp_jax.train.loop import open_checked_split

MODULES = ("semantic", "spatial")
NAMES = {"semantic": "SeGRM", "spatial": "SpGRM"}


def relation_blocks(params) -> list:
    """Names of the blocks that carry a relationship layer, in the network's order."""
    hooks = params.get("hooks", {}) if isinstance(params, dict) else {}
    return [name for name in ENCODER_BLOCKS + DECODER_BLOCKS if any(m in hooks.get(name, {}) for m in MODULES)]


def knocked_out(params, blocks, module: str):
    """params with Theta of `module` zeroed at each of `blocks` (a new pytree; params unchanged)."""
    hooks = dict(params["hooks"])
    for block in blocks:
        if module in hooks[block]:
            hook = dict(hooks[block])
            hook[module] = {**hook[module], "theta": jnp.zeros_like(hook[module]["theta"])}
            hooks[block] = hook
    return {**params, "hooks": hooks}


def knockout_settings(params) -> list:
    """[(name, blocks, modules)] of the rows, in order (see the module docstring)."""
    blocks = relation_blocks(params)
    present = [m for m in MODULES if any(m in params["hooks"][b] for b in blocks)]
    rows = [("every module on", [], [])]
    rows += [(f"{NAMES[m]} off at every block", blocks, [m]) for m in present]
    if len(present) == 2:
        rows.append(("both off at every block", blocks, list(MODULES)))
    rows += [(f"{NAMES[m]} off at {b}", [b], [m]) for b in blocks for m in present if m in params["hooks"][b]]
    return rows


def knockout(source, split: str, *, batch_size: int = 32, progress: bool = True) -> dict:
    """Score `source` (a run directory, a shipped-model folder, None = the shipped model) on `split`
    once per row of knockout_settings. -> {"config", "split", "step", "maps", "rows": [...]}."""
    config, model, params, state, step = load_model(source)
    if not relation_blocks(params):
        raise UserError(f"{config['name']}: the model has no relationship layers (SeGRM / SpGRM) to switch off")
    evaluator = Evaluator(open_checked_split(config, split), model, batch_size, where=f"{config['data']['root']}/{split}")
    rows = []
    settings = knockout_settings(params)
    for i, (name, blocks, modules) in enumerate(settings):
        p = params
        for module in modules:
            p = knocked_out(p, blocks, module)
        if progress:
            print(f"[{i + 1}/{len(settings)}] {name}", flush=True)
        result = evaluator.run(p, state)
        rows.append({"name": name, "blocks": blocks, "modules": modules,
                     **{subset: {k: result[subset][k] for k in ("mIoU", "mF1", "mAcc")} for subset in SUBSETS}})
    return {"config": config["name"], "split": split, "step": step, "maps": result["maps"], "rows": rows}


def knockout_table(result: dict, title: str) -> str:
    """Markdown: one row per setting, mIoU (all, unobserved) and its change against every module on."""
    base = result["rows"][0]
    lines = [f"# {title}", "",
             f"{result['maps']} maps of the {result['split']} split, step {result['step']}; mIoU in %; "
             "'change' = this row minus the first (nothing retrained: rsmp_jax/eval/knockout.py).", "",
             "| setting | mIoU all | change | mIoU unobs. | change |", "|---|---|---|---|---|"]
    for row in result["rows"]:
        cells = []
        for subset in SUBSETS:
            value = row[subset]["mIoU"]
            cells += [fmt(value, "mIoU"), f"{100 * (value - base[subset]['mIoU']):+.2f}"]
        lines.append(f"| {row['name']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
