"""The three perception heads: one fully connected layer + softmax each (Eqs. 3-5).

    y_c = ReLU(W^T y_b + b)   (Eq. 3; `relu_logits=False` drops the ReLU)     y_s = softmax(y_c)   (Eq. 5)

on frozen (N, 1280) bottleneck features y_b; Num = N_b N_out + N_out trainable parameters (Eq. 4).
Features are standardised with the training set's mean and std first (a fixed affine map, so the
head is still one FC layer; it makes Adam's step size mean the same for every feature).

Params: {"norm": {"mean": (F,), "std": (F,)}, "fc": {"w": (F, C), "b": (C,)}}; only "fc" trains.

    params = init(key, feats_train, n_classes)
    params, log = fit(params, key, (x_train, y_train), (x_val, y_val), cfg)   # Adam, rsmp_jax.train.optim
    probs = predict(params, feats, relu_logits)                               # (N, C)
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np

from rsmp_jax.train.optim import adam, apply_updates


def init(key, feats: np.ndarray, n_classes: int) -> dict:
    feats = np.asarray(feats, np.float32)
    mean, std = feats.mean(0), feats.std(0) + 1e-3
    w = jax.random.normal(key, (feats.shape[1], n_classes)) * (0.01 / np.sqrt(feats.shape[1]))
    return {"norm": {"mean": jnp.asarray(mean), "std": jnp.asarray(std)},
            "fc": {"w": w, "b": jnp.asarray(np.full((n_classes,), 0.1, np.float32))}}  # b > 0: every ReLU logit starts alive


def logits(params: dict, feats, relu_logits: bool):
    x = (feats - params["norm"]["mean"]) / params["norm"]["std"]
    y = x @ params["fc"]["w"] + params["fc"]["b"]
    return jax.nn.relu(y) if relu_logits else y


def predict(params: dict, feats, relu_logits: bool):
    return jax.nn.softmax(logits(params, feats, relu_logits), axis=-1)


def _loss(fc, norm, x, y, relu_logits, weight_decay):
    z = logits({"norm": norm, "fc": fc}, x, relu_logits)
    ce = -jnp.mean(jnp.take_along_axis(jax.nn.log_softmax(z), y[:, None], axis=1))
    return ce + weight_decay * jnp.sum(fc["w"] ** 2)


@functools.partial(jax.jit, static_argnames=("epochs", "batch", "lr", "relu_logits", "weight_decay", "select"))
def _train(fc, norm, x, y, x_val, y_val, key, *, epochs, batch, lr, relu_logits, weight_decay, select):
    """All epochs in one compiled scan; with `select`, keeps the FC parameters of the best
    validation accuracy, else the last ones. Per epoch: the mean minibatch loss, the val accuracy."""
    n = y.shape[0]
    steps = n // batch
    opt = adam(lr)
    grad = jax.value_and_grad(_loss)

    def one(carry, idx):
        fc, s = carry
        loss, g = grad(fc, norm, x[idx], y[idx], relu_logits, weight_decay)
        updates, s = opt.update(g, s, fc)
        return (apply_updates(fc, updates), s), loss

    def epoch(carry, e):
        fc, s, best, best_acc = carry
        order = jax.random.permutation(jax.random.fold_in(key, e), n)[:steps * batch].reshape(steps, batch)
        (fc, s), losses = jax.lax.scan(one, (fc, s), order)
        if not select:
            return (fc, s, fc, best_acc), (losses.mean(), best_acc)
        acc = jnp.mean(jnp.argmax(logits({"norm": norm, "fc": fc}, x_val, relu_logits), axis=-1) == y_val)
        better = acc > best_acc
        best = jax.tree.map(lambda new, old: jnp.where(better, new, old), fc, best)
        return (fc, s, best, jnp.maximum(acc, best_acc)), (losses.mean(), acc)

    carry = (fc, opt.init(fc), fc, jnp.float32(-1.0))
    (_, _, best, _), (losses, accs) = jax.lax.scan(epoch, carry, jnp.arange(epochs))
    return best, losses, accs


def fit(params: dict, key, train: tuple, val: tuple, cfg: dict):
    """Adam (rsmp_jax.train.optim) on the FC layer for cfg["epochs"] epochs of shuffled minibatches
    of cfg["batch"]; keeps the parameters of the best validation accuracy (the last ones without
    a validation set). Returns (params, log), log = [{"epoch", "loss" (mean minibatch loss),
    "val_acc" (-1 without a validation set)}] every 10 epochs."""
    x, y = jnp.asarray(train[0]), jnp.asarray(train[1], jnp.int32)
    select = bool(len(val[1]))
    xv, yv = (jnp.asarray(val[0]), jnp.asarray(val[1], jnp.int32)) if select else (x[:1], y[:1])
    fc, losses, accs = _train(params["fc"], params["norm"], x, y, xv, yv, key, epochs=int(cfg["epochs"]),
                              batch=int(min(cfg["batch"], len(train[1]))), lr=float(cfg["lr"]),
                              relu_logits=bool(cfg["relu_logits"]), weight_decay=float(cfg["weight_decay"]), select=select)
    losses, accs = np.asarray(losses), np.asarray(accs)
    if not np.all(np.isfinite(losses)):
        raise FloatingPointError(f"head training diverged (loss {losses[~np.isfinite(losses)][0]})")
    log = [{"epoch": e + 1, "loss": float(losses[e]), "val_acc": float(accs[e])}
           for e in range(len(losses)) if (e + 1) % 10 == 0 or e + 1 == len(losses)]
    return {"norm": params["norm"], "fc": fc}, log


@functools.partial(jax.jit, static_argnames="relu_logits")
def _labels(params, feats, relu_logits):
    return jnp.argmax(logits(params, feats, relu_logits), axis=-1)


def labels(params: dict, feats, relu_logits: bool) -> np.ndarray:
    """(N, F) features -> (N,) predicted class ids."""
    return np.asarray(_labels(params, jnp.asarray(feats), relu_logits))


def accuracy(params: dict, data: tuple, relu_logits: bool) -> float:
    x, y = data
    if len(y) == 0:
        return float("nan")
    return float(np.mean(labels(params, x, relu_logits) == np.asarray(y)))


def metrics(y: np.ndarray, pred: np.ndarray, y_train: np.ndarray, n_classes: int) -> dict:
    """Test labels and predictions -> accuracy, balanced accuracy (mean recall over the classes
    present in `y`), the majority-class baseline (always answering the most frequent class of
    `y_train`: its accuracy and balanced accuracy) and the (C, C) confusion matrix (rows: truth)."""
    y, pred = np.asarray(y), np.asarray(pred)
    conf = np.zeros((n_classes, n_classes), np.int64)
    np.add.at(conf, (y, pred), 1)
    present = conf.sum(1) > 0
    recall = np.diag(conf)[present] / conf.sum(1)[present]
    major = int(np.bincount(y_train, minlength=n_classes).argmax())
    return {"test": int(len(y)), "accuracy": float(np.mean(pred == y)), "balanced_accuracy": float(recall.mean()),
            "classes_in_test": int(present.sum()), "majority_class": major, "majority_accuracy": float(np.mean(y == major)),
            "majority_balanced": float(1.0 / present.sum()), "confusion": conf.tolist()}
