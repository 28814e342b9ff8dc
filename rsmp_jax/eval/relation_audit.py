"""The L_A audit: how low can the semantic relationship loss go, given M_p from the input map?

With hard rows (pooling "majority": one-hot or zero, "majority_uniform": one-hot or 1/C), every node
of a map has a type t in {observed class 0..C-1, C = unobserved}, and the logit of a pair is
L[t_i, t_j] of the (C + 1) x (C + 1) table that A_obj makes (`rsmp_jax.graph.propagate.type_logits`).
The BCE of a pair type (a, b) with n_ab pairs of which s_ab are same-label is smallest at the logit
of its same-label fraction f = s / n, where it is n H(f) (H the binary entropy, nats), so:

- per-map floor: each map's own best table (A_obj = W1 X W2 is computed per example, so a network
  could in principle reach it): mean over maps of sum_ab n_ab H(f_ab) / N^2, with the pairs that
  A_obj cannot move (zero rows: any pair with an unobserved node has logit 0) at log 2. With
  uniform rows every entry of the table is free as long as one class is absent from the map's
  observed types (the absent classes' entries of A_obj set the unobserved row and column; the
  audit counts the maps where that fails: none on our maps);
- pooled floor: one table for the whole split (what an A_obj that ignores its input reaches):
  the same over the summed counts; with uniform rows the table's entries are coupled (the
  unobserved row is the mean of the class rows), so it is minimised numerically over A_obj.

`type_label_counts` gives each map's (C + 1, C) counts T[type, label]; n = r r^T (r the row sums)
and s = T T^T. `dependent_fraction`: the share of pairs whose logit A_obj moves at all.

    audit = audit_split(root, split, block, pooling)     # a JSON-able dict (rsmp relation-audit run)
    text = audit_table(audits, records_root)             # the Markdown table (rsmp relation-audit table)
"""

import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from rsmp_jax.classes import NUM_CLASSES
from rsmp_jax.errors import UserError
from rsmp_jax.graph.pooling import HARD_ROWS, pool_labels, pool_map
from rsmp_jax.nn.unet import DECODER_BLOCKS, DOWNSAMPLING, ENCODER_BLOCKS
from rsmp_jax.train.rundir import final_mean

# block -> stride of its features against the 64 x 64 map (rsmp_jax.nn.unet's table)
STRIDES = {"layer0": 2, "layer1": 4, "layer2": 8, "layer3": 16, "layer4": 32,
           "up3": 16, "up2": 8, "up1": 4, "up0": 2, "full": 1}
assert set(STRIDES) == set(ENCODER_BLOCKS + DECODER_BLOCKS) and max(STRIDES.values()) == DOWNSAMPLING
# the table's copy in docs/models.md lies between these lines
AUDIT_BEGIN = "<!-- L_A audit: written by `make tables` (rsmp relation-audit table), do not edit by hand -->"
AUDIT_END = "<!-- end of L_A audit -->"
LAST_STEPS = 300  # the committed runs' final L_A: the mean of their logged relation_bce over these last steps


def node_types(m):
    """(B, h, w, C) hard rows (one-hot, zero or uniform) -> (B, h, w) int32 types: the row's class, or C
    where it is not one-hot."""
    c = m.shape[-1]
    one_hot = m > 0.5 * (1.0 + 1.0 / c)
    return jnp.where(one_hot.any(-1), jnp.argmax(one_hot, -1), c).astype(jnp.int32)


@jax.jit
def _counts(m, labels):
    types = node_types(m)
    c = m.shape[-1]
    pair = types * c + labels
    return jax.vmap(lambda p: jnp.bincount(p.reshape(-1), length=(c + 1) * c))(pair).reshape(-1, c + 1, c)


def type_label_counts(maps, labels, out_hw, pooling: str):
    """maps (B, H, W, C), labels (B, H, W) -> (B, C + 1, C) int: nodes of each type with each label at
    the block's resolution out_hw, M_p pooled as `pooling` (a mode with hard rows)."""
    if HARD_ROWS.get(pooling) is None:
        raise UserError(f"relation audit: pooling {pooling!r} has no closed-form floor; use one of "
                        f"{', '.join(k for k, v in HARD_ROWS.items() if v)}")
    m = pool_map(jnp.asarray(maps), out_hw, pooling)
    return np.asarray(_counts(m, pool_labels(jnp.asarray(labels), out_hw, maps.shape[-1])))


def _entropy_sum(s, n):
    """sum over entries of n H(s / n) in nats (0 where n = 0)."""
    s, n = np.asarray(s, np.float64), np.asarray(n, np.float64)
    f = np.divide(s, n, out=np.zeros_like(s), where=n > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -(np.where(f > 0, f * np.log(f), 0.0) + np.where(f < 1, (1 - f) * np.log1p(-f), 0.0))
    return float(np.sum(np.where(n > 0, n * h, 0.0)))


def pair_stats(counts):
    """(C + 1, C) type x label counts of one map (or summed) -> (n, s), each (C + 1, C + 1) pair counts."""
    counts = np.asarray(counts, np.float64)
    r = counts.sum(1)
    return np.outer(r, r), counts @ counts.T


def map_floor(counts, hard: str) -> float:
    """The closed-form least sum of pair BCEs of one map (nats, summed over its N^2 pairs)."""
    n, s = pair_stats(counts)
    if hard == "uniform":
        return _entropy_sum(s, n)
    c = counts.shape[1]
    fixed = n[c, :].sum() + n[:, c].sum() - n[c, c]     # pairs with an unobserved node: logit 0
    return _entropy_sum(s[:c, :c], n[:c, :c]) + fixed * math.log(2.0)


def _uniform_table_floor(n, s, steps: int = 3000):
    """min over A (C x C) of sum_ab n_ab softplus(L_ab) - s_ab L_ab, L = P A P^T with P the one-hot
    prototypes and the uniform row (coupled entries); Adam on the convex objective -> nats."""
    c = n.shape[0] - 1
    prototypes = jnp.concatenate([jnp.eye(c), jnp.full((1, c), 1.0 / c)])
    n, s = jnp.asarray(n / n.sum(), jnp.float32), jnp.asarray(s / n.sum(), jnp.float32)

    def objective(a):
        logits = prototypes @ a @ prototypes.T
        return jnp.sum(n * jax.nn.softplus(logits) - s * logits)

    grad = jax.jit(jax.value_and_grad(objective))
    a, mom, vel = jnp.zeros((c, c)), jnp.zeros((c, c)), jnp.zeros((c, c))
    best = float("inf")
    for step in range(1, steps + 1):
        value, g = grad(a)
        best = min(best, float(value))
        mom, vel = 0.9 * mom + 0.1 * g, 0.999 * vel + 0.001 * g * g
        a = a - 0.05 * (mom / (1 - 0.9 ** step)) / (jnp.sqrt(vel / (1 - 0.999 ** step)) + 1e-12)
    return best


def floors(counts_per_map, hard: str) -> dict:
    """counts_per_map (M, C + 1, C) -> per-map and pooled floors (mean BCE over pairs, nats), the share
    of pairs A_obj moves, the observed-node share, and the maps where the per-map closed form is not exact."""
    counts_per_map = np.asarray(counts_per_map)
    m, c = counts_per_map.shape[0], counts_per_map.shape[2]
    nodes = counts_per_map[0].sum()
    per_map = [map_floor(k, hard) / nodes ** 2 for k in counts_per_map]
    observed = counts_per_map[:, :c].sum((1, 2))                      # observed nodes per map
    all_present = int(np.sum((counts_per_map[:, :c].sum(2) > 0).all(1)))
    n, s = (sum(x) for x in zip(*(pair_stats(k) for k in counts_per_map)))
    pooled = (_uniform_table_floor(n, s) if hard == "uniform"
              else _entropy_sum(s[:c, :c], n[:c, :c]) / n.sum()
              + (n.sum() - n[:c, :c].sum()) / n.sum() * math.log(2.0))
    dependent = 1.0 if hard == "uniform" else float(np.sum(observed.astype(np.float64) ** 2) / (m * nodes ** 2))
    return {"floor_per_map": float(np.mean(per_map)), "floor_pooled": float(pooled), "dependent_pairs": dependent,
            "observed_nodes": float(observed.sum() / (m * nodes)), "maps_not_exact": all_present if hard == "uniform" else 0}


def audit_split(root, split: str, block: str = "full", pooling: str = "majority", batch_size: int = 64,
                progress: bool = True) -> dict:
    """The floors of L_A at `block` over a dataset split (M_p pooled as `pooling`)."""
    from tqdm import tqdm

    from rsmp_jax.data.dataset import open_split

    if block not in STRIDES:
        raise UserError(f"relation audit: unknown block {block!r}; blocks: {', '.join(STRIDES)}")
    data = open_split(root, split)
    h, w, _ = data.map_shape
    out_hw = (h // STRIDES[block], w // STRIDES[block])
    counts = []
    batches = data.batches(batch_size, seed=0, epoch=0, shuffle=False, drop_last=False)
    for batch in tqdm(batches, total=-(-data.num_maps // batch_size), desc=f"relation audit {split}",
                      unit="batch", disable=not progress):
        counts.append(type_label_counts(batch["map"], batch["labels"], out_hw, pooling))
    result = floors(np.concatenate(counts), HARD_ROWS[pooling])
    return {"data": str(root), "split": split, "block": block, "resolution": list(out_hw), "pooling": pooling,
            "num_maps": data.num_maps, "log2": math.log(2.0), **result}


def _trained_runs(records_root):
    """{(data root, pooling): [(run name, final L_A)]} of the records whose model trains L_A with M_p
    from the input (the floor's premise; a belief M_p's L_A is another loss, over every pair)."""
    found = {}
    for config_path in sorted(Path(records_root).glob("*/config.json")):
        config = json.loads(config_path.read_text())
        final = final_mean(config_path.parent, "relation_bce", LAST_STEPS)
        if final is None or config["model"].get("m_p", "input") != "input":
            continue
        key = (config["data"]["root"], config["model"].get("pooling", "majority"))
        found.setdefault(key, []).append((config_path.parent.name, final))
    return found


def _runs_cell(runs) -> str:
    if not runs:
        return "-"
    finals = [v for _, v in runs]
    groups = {}
    for name, _ in runs:
        groups.setdefault(name.rsplit("-s", 1)[0], []).append(name)
    span = f"{finals[0]:.4f}" if len(finals) == 1 else f"{min(finals):.4f}-{max(finals):.4f}"
    return (f"{span} ({len(finals)} run{'s' if len(finals) > 1 else ''}: "
            + ", ".join(f"{g} x{len(v)}" for g, v in groups.items()) + ")")


def audit_table(audits: list, records_root) -> str:
    """Markdown: one row an audit (dataset, split, block, pooling), the committed runs' final L_A beside it."""
    runs = _trained_runs(records_root)
    lines = ["| data | split | block | pooling | maps | observed nodes | pairs A_obj moves | floor, per map | "
             "floor, one table | final L_A of the committed runs (last 300 steps) |",
             "|---|---|---|---|---:|---:|---:|---:|---:|---|"]
    for a in sorted(audits, key=lambda a: (a["data"], a["split"], a["block"], a["pooling"])):
        trained = runs.get((a["data"], a["pooling"]), []) if (a["split"], a["block"]) == ("train", "full") else []
        lines.append(f"| {a['data']} | {a['split']} | {a['block']} ({a['resolution'][0]}x{a['resolution'][1]}) | "
                     f"{a['pooling']} | {a['num_maps']} | {100 * a['observed_nodes']:.1f} % | "
                     f"{100 * a['dependent_pairs']:.1f} % | {a['floor_per_map']:.4f} | {a['floor_pooled']:.4f} | "
                     f"{_runs_cell(trained)} |")
    return "\n".join(lines) + f"\n\nlog 2 = {math.log(2.0):.4f} (the loss of logit 0 everywhere). {NUM_CLASSES} classes.\n"
