"""Map-prediction metrics from one confusion matrix and one calibration histogram accumulated over a
whole split.

    counts = confusion_matrix(pred, labels, mask, num_classes)   # jnp; (C, C) int32, rows = truth
    bins = calibration_bins(logits, labels, mask)                # jnp; (3, ECE_BINS) float32
    s = scores(confusion)                                         # numpy; plain floats and lists
    e = expected_calibration_error(bins)                          # numpy; a float

For class c with TP = confusion[c, c], FN = row sum - TP, FP = column sum - TP:
IoU_c = TP / (TP + FP + FN), F1_c = 2 TP / (2 TP + FP + FN), Acc_c = TP / (TP + FN) (the per-class
pixel accuracy that L2M and the RSMPNet paper average as mAcc). mIoU, mF1 and mAcc are the means
over the classes present in the ground truth (row sum > 0); absent classes are None per class.
All values are fractions in [0, 1] (tables print mIoU and mAcc in %, mF1 as a fraction, like the
paper's Tables 1-3).

Beyond the paper (docs/training.md, "Evaluation"):
- objects_through_walls = (cells predicted as an object class whose truth is structure or void) /
  (cells predicted as an object class), from the confusion matrix; OBJECT_CLASSES are all classes but
  void, structure, free_space and door (a door is part of a wall's line, so a door predicted on the
  wall beside it is a localisation error, not an object through the wall). None if nothing is
  predicted as an object.
- ece: expected calibration error of the top-1 class probability, ECE_BINS equal-width bins of
  confidence ((k - 1) / 15, k / 15]: sum over bins of (n_bin / n) |accuracy_bin - mean confidence_bin|.
"""

import jax
import jax.numpy as jnp
import numpy as np

from rsmp_jax.classes import DOOR, FREE_SPACE, NUM_CLASSES, STRUCTURE, VOID

ECE_BINS = 15
OBJECT_CLASSES = tuple(c for c in range(NUM_CLASSES) if c not in (VOID, STRUCTURE, FREE_SPACE, DOOR))
WALL_OR_OUTSIDE = (STRUCTURE, VOID)


def confusion_matrix(pred, labels, mask, num_classes: int):
    """pred, labels (...,) int; mask (...,) bool (cells that count) -> (C, C) int32, rows = truth."""
    index = labels.reshape(-1) * num_classes + pred.reshape(-1)
    counts = jnp.zeros(num_classes * num_classes, jnp.int32).at[index].add(mask.reshape(-1).astype(jnp.int32))
    return counts.reshape(num_classes, num_classes)


def calibration_bins(logits, labels, mask, bins: int = ECE_BINS):
    """logits (..., C), labels (...,) int, mask (...,) bool -> (3, bins) float32: per confidence bin
    the number of counted cells, the sum of their top-1 probabilities and the number predicted right."""
    probs = jax.nn.softmax(logits.astype(jnp.float32), -1)
    confidence = jnp.max(probs, -1).reshape(-1)
    correct = (jnp.argmax(probs, -1) == labels).reshape(-1).astype(jnp.float32)
    index = jnp.clip(jnp.ceil(confidence * bins).astype(jnp.int32) - 1, 0, bins - 1)
    weight = mask.reshape(-1).astype(jnp.float32)
    rows = jnp.stack([weight, weight * confidence, weight * correct])          # (3, n)
    return jnp.zeros((3, bins), jnp.float32).at[:, index].add(rows)


def expected_calibration_error(bins) -> float:
    """(3, B) from calibration_bins, summed over a split -> ECE in [0, 1] (nan if no cell counted)."""
    count, confidence, correct = np.asarray(bins, np.float64)
    if count.sum() == 0:
        return float("nan")
    return float(np.sum(np.abs(correct - confidence)) / count.sum())


def objects_through_walls(confusion):
    """(27, 27) counts, rows = truth -> the fraction of object predictions on structure or void, or None."""
    confusion = np.asarray(confusion, np.float64)
    predicted_objects = confusion[:, OBJECT_CLASSES].sum()
    if predicted_objects == 0:
        return None
    return float(confusion[np.ix_(WALL_OR_OUTSIDE, OBJECT_CLASSES)].sum() / predicted_objects)


def scores(confusion) -> dict:
    """(C, C) counts, rows = truth -> {"mIoU", "mF1", "mAcc", "pixel_acc", "cells", "present",
    "support" (ground-truth cells per class), "iou", "f1", "acc"} (per-class lists, None where the
    class is absent from the ground truth)."""
    confusion = np.asarray(confusion, np.float64)
    tp = np.diag(confusion)
    truth, predicted = confusion.sum(axis=1), confusion.sum(axis=0)
    fn, fp = truth - tp, predicted - tp
    present = truth > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        per_class = {"iou": tp / (tp + fp + fn), "f1": 2 * tp / (2 * tp + fp + fn), "acc": tp / truth}
    result = {"cells": int(confusion.sum()), "pixel_acc": float(tp.sum() / max(confusion.sum(), 1)),
              "present": present.tolist(), "support": truth.astype(np.int64).tolist()}
    for name, mean_name in (("iou", "mIoU"), ("f1", "mF1"), ("acc", "mAcc")):
        values = per_class[name]
        result[mean_name] = float(values[present].mean()) if present.any() else float("nan")
        result[name] = [float(v) if p else None for v, p in zip(values, present)]
    return result
