"""Episode metrics and their summaries.

`spl(success, shortest_m, taken_m)` = success * shortest / max(shortest, taken) (Anderson et al. 2018).
`summarise(records)` -> {"episodes", and for each of METRICS: {"mean", "ci95"}} with ci95 the half-width
1.96 * standard error (sample std / sqrt(n); 0 for one episode); `by_target(records)` the same per class.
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
