"""A map dataset's records: one per shard (written beside it) and the manifest over all of them.

    shard_record(path, arrays) -> {"file", "num_maps", "sha256", "bytes", "class_cells", "class_maps",
                                   "observed_cells", "observed_class_cells", "observed_agreeing_cells",
                                   "episodes", "scene_seeds"}
    make_manifest(protocol, source, {split: [shard records]}) -> the manifest.json dict

Class statistics count cells of the ground truth (`class_cells`), maps in which a class appears
(`class_maps`), and the same over the cells observed in the input (`observed_*`).
"""

from pathlib import Path

import numpy as np

from rsmp_jax.classes import NAMES, NUM_CLASSES
from rsmp_jax.data.shards import sha256
from rsmp_jax.mapping import MapConfig

FORMAT = "rsmp-map-dataset/1"


def shard_record(path: Path, arrays: dict) -> dict:
    labels, observed = arrays["labels"].astype(np.int64), arrays["observed"]
    predicted = arrays["map"].argmax(-1)
    n = len(labels)
    present = np.zeros((n, NUM_CLASSES), bool)
    present[np.repeat(np.arange(n), labels[0].size), labels.reshape(-1)] = True
    return {"file": path.name, "num_maps": n, "sha256": sha256(path), "bytes": path.stat().st_size,
            "class_cells": np.bincount(labels.reshape(-1), minlength=NUM_CLASSES).tolist(),
            "class_maps": present.sum(0).tolist(),
            "observed_cells": int(observed.sum()),
            "observed_class_cells": np.bincount(labels[observed], minlength=NUM_CLASSES).tolist(),
            "observed_agreeing_cells": int((predicted == labels)[observed].sum()),
            "episodes": sorted(set(arrays["episode"].tolist())),
            "scene_seeds": sorted(set(arrays["scene_seed"].tolist()))}


def make_manifest(protocol: dict, source: str, records: dict) -> dict:
    config = MapConfig(**protocol["mapping"])
    splits = {}
    for split, shards in records.items():
        total = {k: np.sum([r[k] for r in shards], axis=0).tolist() if shards else [0] * NUM_CLASSES
                 for k in ("class_cells", "class_maps", "observed_class_cells")}
        observed = sum(r["observed_cells"] for r in shards)
        agreeing = sum(r["observed_agreeing_cells"] for r in shards)
        splits[split] = {
            "num_maps": sum(r["num_maps"] for r in shards),
            "num_episodes": len({e for r in shards for e in r["episodes"]}),
            "scene_seeds": sorted({s for r in shards for s in r["scene_seeds"]}),
            "shards": [{k: r[k] for k in ("file", "num_maps", "sha256", "bytes")} for r in shards],
            "stats": {**total, "observed_cells": observed,
                      "observed_agreement": agreeing / observed if observed else None},
        }
    return {
        "format": FORMAT, "protocol": protocol, "source": source,
        "map_shape": [config.map_size, config.map_size, NUM_CLASSES], "classes": list(NAMES),
        "mapping": {f: getattr(config, f) for f in config.__dataclass_fields__},
        "storage": "per split, shards of compressed npz: map float16 probabilities, labels uint8, observed bool",
        "splits": splits,
    }
