"""Map-prediction metrics from one confusion matrix accumulated over a whole split.

    counts = confusion_matrix(pred, labels, mask, num_classes)   # jnp; (C, C) int32, rows = truth
    s = scores(confusion)                                         # numpy; plain floats and lists

For class c with TP = confusion[c, c], FN = row sum - TP, FP = column sum - TP:
IoU_c = TP / (TP + FP + FN), F1_c = 2 TP / (2 TP + FP + FN), Acc_c = TP / (TP + FN) (the per-class
pixel accuracy that L2M and the RSMPNet paper average as mAcc). mIoU, mF1 and mAcc are the means
over the classes present in the ground truth (row sum > 0); absent classes are None per class.
All values are fractions in [0, 1] (tables print mIoU and mAcc in %, mF1 as a fraction, like the
paper's Tables 1-3).
"""

import jax.numpy as jnp
import numpy as np


def confusion_matrix(pred, labels, mask, num_classes: int):
    """pred, labels (...,) int; mask (...,) bool (cells that count) -> (C, C) int32, rows = truth."""
    index = labels.reshape(-1) * num_classes + pred.reshape(-1)
    counts = jnp.zeros(num_classes * num_classes, jnp.int32).at[index].add(mask.reshape(-1).astype(jnp.int32))
    return counts.reshape(num_classes, num_classes)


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
