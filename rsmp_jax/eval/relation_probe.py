"""The relation probe: how much do the classes seen anywhere in a map tell about its unobserved cells?

With M_p from the input, every unobserved node has the same M_p row, so SeGRM sends each of them
the same message, a class-pooled average over the map (docs/models.md): what it can add to a hidden
cell depends on which classes the map shows, not on where the cell lies. The probe measures the
most such a position-free message could say, by fitting a small net from a map's observed classes
to the labels of its unobserved cells (train), its regularisation chosen on val, scored on test:

    features   f = log1p(counts of the observed cells' argmax classes), (C,) a map
    targets    h = counts of the unobserved cells' true labels, (K,) a map (K = C, or the object
               classes only: then q says which furniture a hidden object cell is)
    prior      one distribution for every map (train's histogram)
    probe      q = softmax(MLP(f)), fitted on train (Adam, full batch); its weight decay and its number of
               steps (early stopping) those of least cross-entropy on val: the houses differ between
               splits, and a net that memorises train's houses says nothing of new ones
    ceiling    each map's own histogram h / sum(h): the best any position-free guess can be

each scored as cross-entropy per hidden cell, -sum_maps sum_k h_k log q_k / sum_maps sum_k h_k (nats).
information = prior - probe, out of at most prior - ceiling; share = their ratio. A share near 1
says the observed classes decide what the hidden cells hold (the control maps' rule: docs/control.md);
near 0, that a relation over classes has nothing to pass on there.

    counts = split_counts(root, split)                  # observed-class and hidden-label counts per map
    result = probe_split(root, "objects")               # a JSON-able dict (rsmp relation-audit probe)
    text = probe_table(results)                         # the Markdown table (rsmp relation-audit table)
"""

import jax
import jax.numpy as jnp
import numpy as np

from rsmp_jax.classes import NUM_CLASSES
from rsmp_jax.errors import UserError
from rsmp_jax.eval.metrics import OBJECT_CLASSES
from rsmp_jax.nn.layers import dense
from rsmp_jax.train.optim import adam, apply_updates

# the table's copy in docs/models.md lies between these lines
PROBE_BEGIN = "<!-- relation probe: written by `make tables` (rsmp relation-audit table), do not edit by hand -->"
PROBE_END = "<!-- end of relation probe -->"
TARGETS = {"all": tuple(range(NUM_CLASSES)), "objects": OBJECT_CLASSES}
HIDDEN, STEPS, LEARNING_RATE, EVAL_EVERY = 64, 2000, 1e-2, 100   # the probe's net and its fit
WEIGHT_DECAYS = (0.0, 1e-3, 1e-2, 1e-1)                           # tried; the one (and step) of least CE on val


def map_counts(maps, labels, observed):
    """maps (B, H, W, C), labels (B, H, W), observed (B, H, W) bool -> (seen (B, C), hidden (B, C)) int:
    per map, the observed cells' argmax classes and the unobserved cells' true labels, counted."""
    c = maps.shape[-1]
    seen = np.where(observed, np.argmax(maps, -1), c).reshape(len(maps), -1)
    hidden = np.where(observed, c, labels).reshape(len(maps), -1)
    rows = np.arange(len(maps))[:, None] * (c + 1)          # one bincount for the batch: map b's ids offset by b (C + 1)
    count = lambda ids: np.bincount((ids + rows).ravel(), minlength=len(maps) * (c + 1)).reshape(-1, c + 1)[:, :c]
    return count(seen), count(hidden)


def split_counts(root, split: str, batch_size: int = 64, progress: bool = True):
    """map_counts over every map of a dataset split -> (seen (M, C), hidden (M, C))."""
    from tqdm import tqdm

    from rsmp_jax.data.dataset import open_split

    data = open_split(root, split)
    parts = [map_counts(b["map"], b["labels"], b["observed"])
             for b in tqdm(data.batches(batch_size, seed=0, epoch=0, shuffle=False, drop_last=False),
                           total=-(-data.num_maps // batch_size), desc=f"relation probe {split}", unit="batch",
                           disable=not progress)]
    return tuple(np.concatenate(p) for p in zip(*parts))


def cross_entropy(q, h) -> float:
    """q (M, K) or (K,) probabilities, h (M, K) counts -> nats per counted cell (0 log 0 = 0)."""
    q, h = np.broadcast_to(np.asarray(q, np.float64), np.shape(h)), np.asarray(h, np.float64)
    terms = np.where(h > 0, h * np.log(np.where(h > 0, q, 1.0)), 0.0)
    return float(-terms.sum() / h.sum()) + 0.0   # + 0.0: no "-0.000" where every term is 0


def _features(seen):
    return jnp.log1p(jnp.asarray(seen, jnp.float32))


def fit_probe(fit, choose, key, weight_decays=WEIGHT_DECAYS, steps: int = STEPS):
    """The probe's MLP (C -> HIDDEN -> relu -> K) fitted on `fit` = (seen (M, C), hidden (M, K)) counts to
    minimise the hidden cells' cross-entropy (Adam, full batch), for each weight decay; the weights of the
    (weight decay, step) whose cross-entropy on `choose` is least (checked every EVAL_EVERY steps) ->
    (predict: seen (M, C) -> q (M, K), {"weight_decay", "step"})."""
    (seen, hidden), (seen_choose, hidden_choose) = fit, choose
    first, second = dense(HIDDEN), dense(hidden.shape[1])
    k1, k2 = jax.random.split(key)
    init = {"first": first.init(k1, (seen.shape[1],))[1], "second": second.init(k2, (HIDDEN,))[1]}
    logits = lambda p, f: second.apply(p["second"], jax.nn.relu(first.apply(p["first"], f)))
    f, h = _features(seen), jnp.asarray(hidden, jnp.float32)
    loss = lambda p: -jnp.sum(h * jax.nn.log_softmax(logits(p, f))) / jnp.sum(h)
    predict = lambda p: lambda s: np.asarray(jax.nn.softmax(logits(p, _features(s))))
    best = (float("inf"), None, None)
    for weight_decay in weight_decays:
        opt = adam(LEARNING_RATE, weight_decay=weight_decay)

        @jax.jit
        def update(p, state):
            updates, state = opt.update(jax.grad(loss)(p), state, p)
            return apply_updates(p, updates), state

        params, state = init, opt.init(init)
        for step in range(1, steps + 1):
            params, state = update(params, state)
            if step % EVAL_EVERY == 0:
                score = cross_entropy(predict(params)(seen_choose), hidden_choose)
                if score < best[0]:
                    best = (score, params, {"weight_decay": weight_decay, "step": step})
    return predict(best[1]), best[2]


def _with_hidden(counts):
    """Keep the maps with at least one hidden cell to score."""
    seen, hidden = counts
    keep = hidden.sum(1) > 0
    return seen[keep], hidden[keep]


def probe_counts(fit, choose, scored, key, weight_decays=WEIGHT_DECAYS) -> dict:
    """fit, choose, scored: (seen (M, C), hidden (M, K)) counts -> the prior, probe and ceiling
    cross-entropies (nats per hidden cell) on `scored`, the probe fitted on `fit` with its weight decay and
    steps chosen on `choose`, its cross-entropy on `fit` beside, and the information it finds."""
    fit, choose, (seen, hidden) = (_with_hidden(c) for c in (fit, choose, scored))
    predict, chosen = fit_probe(fit, choose, key, weight_decays)
    prior = cross_entropy(fit[1].sum(0) / fit[1].sum(), hidden)
    probe = cross_entropy(predict(seen), hidden)
    ceiling = cross_entropy(hidden / hidden.sum(1, keepdims=True), hidden)
    possible = prior - ceiling
    return {"prior": prior, "probe": probe, "ceiling": ceiling, "probe_on_fit": cross_entropy(predict(fit[0]), fit[1]),
            "information": prior - probe, "possible": possible,
            "share": (prior - probe) / possible if possible > 0 else float("nan"), "chosen": chosen,
            "maps": int(len(seen)), "hidden_cells_per_map": float(hidden.sum() / len(seen))}


def probe_split(root, targets: str = "all", splits=("train", "val", "test"), seed: int = 0,
                progress: bool = True) -> dict:
    """The probe of a dataset for the labels `targets`: fitted on splits[0], its weight decay and steps
    chosen on splits[1], scored on splits[2]."""
    if targets not in TARGETS:
        raise UserError(f"relation probe: unknown targets {targets!r}; one of {', '.join(TARGETS)}")
    if len(set(splits)) != 3:
        raise UserError(f"relation probe: fit, choose and score on three different splits (got {', '.join(splits)})")
    columns = list(TARGETS[targets])
    counts = [(seen, hidden[:, columns]) for seen, hidden in (split_counts(root, s, progress=progress) for s in splits)]
    result = probe_counts(*counts, jax.random.PRNGKey(seed))
    return {"data": str(root), "splits": list(splits), "targets": targets, "classes": len(columns), "seed": seed,
            "net": {"hidden": HIDDEN, "steps": STEPS, "learning_rate": LEARNING_RATE,
                    "weight_decays": list(WEIGHT_DECAYS), "eval_every": EVAL_EVERY}, **result}


def probe_table(results: list) -> str:
    """Markdown: one row a probe result (dataset, hidden labels)."""
    lines = ["| data | hidden labels | test maps | hidden cells a map | prior | probe (on train) | ceiling | "
             "information: prior - probe | at most: prior - ceiling | share | chosen on val |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in sorted(results, key=lambda r: (r["data"], r["targets"])):
        what = "every class" if r["targets"] == "all" else f"object classes ({r['classes']})"
        lines.append(f"| {r['data']} | {what} | {r['maps']} | {r['hidden_cells_per_map']:.0f} | {r['prior']:.3f} | "
                     f"{r['probe']:.3f} ({r['probe_on_fit']:.3f}) | {r['ceiling']:.3f} | {r['information']:.3f} | "
                     f"{r['possible']:.3f} | {100 * r['share']:.0f} % | weight decay {r['chosen']['weight_decay']:g}, "
                     f"step {r['chosen']['step']} |")
    return "\n".join(lines) + ("\n\nCross-entropy of the test split's hidden cells, nats a cell; the probe fitted on "
                               "train, its weight decay and steps chosen on val.\n")
