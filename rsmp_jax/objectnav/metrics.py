"""Episode metrics and their summaries.

`spl(success, shortest_m, taken_m)` = success * shortest / max(shortest, taken) (Anderson et al. 2018).
`summarise(records)` -> {"episodes", and for each of METRICS: {"mean", "ci95"}} with ci95 the half-width
1.96 * standard error (sample std / sqrt(n); 0 for one episode); `by_target(records)` the same per class;
`paired(first, second)` compares two rows on the same episodes (lists in the same episode order): the
per-episode differences second - first of success and SPL (mean, ci95), and how many episodes only one
of the two succeeded in.
"""

import math

METRICS = ("success", "spl", "final_m", "steps")


def spl(success: bool, shortest_m: float, taken_m: float) -> float:
    return float(success) * shortest_m / max(shortest_m, taken_m) if shortest_m > 0 else float(success)


def mean_ci(values) -> dict:
    n = len(values)
    mean = sum(values) / n
    var = sum((v - mean) ** 2 for v in values) / (n - 1) if n > 1 else 0.0
    return {"mean": mean, "ci95": 1.96 * math.sqrt(var / n)}


def summarise(records: list) -> dict:
    return {"episodes": len(records), **{m: mean_ci([float(r[m]) for r in records]) for m in METRICS}}


def by_target(records: list) -> dict:
    targets = sorted({r["target"] for r in records})
    return {t: summarise([r for r in records if r["target"] == t]) for t in targets}


def paired(first: list, second: list) -> dict:
    if [r["id"] for r in first] != [r["id"] for r in second]:
        raise ValueError("paired: the two rows must list the same episodes in the same order")
    return {"episodes": len(first),
            **{m: mean_ci([float(b[m]) - float(a[m]) for a, b in zip(first, second)]) for m in ("success", "spl")},
            "only_first": sum(bool(a["success"]) and not b["success"] for a, b in zip(first, second)),
            "only_second": sum(bool(b["success"]) and not a["success"] for a, b in zip(first, second))}
