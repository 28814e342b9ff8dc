"""How often the shipped M5 predicts a goal class in unobserved cells, per threshold (choosing goal_p on val).

    PYTHONPATH=. .venv/bin/python experiments/results/objectnav/probe_goal_threshold.py   # needs data/maps/cpu

The first 48 maps of the cpu val split's first shard; for each goal class, over the unobserved cells:
recall (share of the class's true cells whose predicted probability reaches the threshold) and precision.
"""

import glob

import numpy as np

from rsmp_jax.classes import ID
from rsmp_jax.objectnav.episodes import GOAL_CLASSES
from rsmp_jax.objectnav.predictors import load_predictor

_, predict = load_predictor([None], (64, 64, 27))
data = np.load(sorted(glob.glob("data/maps/cpu/val/*.npz"))[0], allow_pickle=False)
maps, labels, observed = data["map"][:48].astype(np.float32), data["labels"][:48], data["observed"][:48]
probs = np.array([predict(m)[0] for m in maps])
print("| class | true unobserved cells | " + " | ".join(f"recall / precision at {t}" for t in (0.05, 0.1, 0.2, 0.3)) + " |")
print("|---" * 6 + "|")
for name in GOAL_CLASSES:
    c, unseen = ID[name], ~observed
    pos, neg = probs[..., c][unseen & (labels == c)], probs[..., c][unseen & (labels != c)]
    cells = [f"{(pos >= t).mean():.2f} / {(pos >= t).sum() / max((pos >= t).sum() + (neg >= t).sum(), 1):.2f}"
             for t in (0.05, 0.1, 0.2, 0.3)] if pos.size else ["-"] * 4
    print(f"| {name} | {pos.size} | " + " | ".join(cells) + " |")
