"""Map-dataset protocols (plain data) for `rsmp build-dataset` (rsmp_jax/data/build.py).

    rsmp build-dataset --protocol smoke --out data/maps/smoke          # seconds
    rsmp build-dataset --protocol cpu --out data/maps/cpu --workers 2  # 98 s on 2 cores (docs/mapping.md)
    rsmp build-dataset --protocol paper --out data/maps/paper --workers 16

A protocol: `maps` per split (exact counts), how episodes are made (`sim`: SimConfig fields;
`episodes_per_scene`: episodes sharing one generated scene), which steps become samples
(`sampling`: "end" = the last step of each episode, "last" = its last `last_steps` steps (the
authors' loader feeds the last 4), "step" = every step, so an episode of T steps gives T maps; the
last episode of a split is cut to hit the count), `mapping`
(MapConfig fields, rsmp_jax/mapping/config.py), and `episodes_per_shard` (what a kill can lose).
The paper's counts are its section 4.1: 39,256 / 5,100 / 5,404 accumulated maps.

CONTROL holds the relational control benchmark's protocols (issue 31, docs/control.md): maps made by
rsmp_jax.data.control instead of the simulator, built by the same command
(`rsmp build-dataset --protocol control --out data/maps/control`, seconds). Their keys: `maps` per
split, `maps_per_shard`, `seed`, `table` (key class -> hidden class, one to one), `distractors`
(classes of the other objects of the key room), `min_distance` (cells between the nearest key and
hidden cells, more than), `hidden_size` (side of the hidden square, placement "centre"), `placement`
("centre": the hidden room's centre; "mirror": the key's point mirror across the map centre),
`blur` (probability that a frame sees a neighbour's label) and `mapping` (MapConfig fields: map size
and epsilon).
"""

BASE = {
    "sim": {"steps": 10},             # Fig. 4 of the paper shows 10-step episodes
    "mapping": {},                    # MapConfig defaults
    "sampling": "step",
    "episodes_per_scene": 8,
    "episodes_per_shard": 16,
}

PROTOCOLS = {
    "paper": {"maps": {"train": 39256, "val": 5100, "test": 5404}, "episodes_per_scene": 16,
              "episodes_per_shard": 32},
    # Many houses, few maps each (issue 11): 400 / 60 / 100 houses of 3 episodes, the last 4 steps
    # of each episode as samples (steps 6-9 of 10, as the authors' loader), so test holds 1,200
    # maps from 100 houses.
    "cpu": {"maps": {"train": 4800, "val": 720, "test": 1200}, "episodes_per_scene": 3, "sampling": "last",
            "last_steps": 4},
    # The cpu protocol with six times the training houses (2,400 train houses, 28,800 maps); val and
    # test are cpu's own (the same episode plan), so val figures compare directly (issue 11's budget).
    "cpu_houses": {"maps": {"train": 28800, "val": 720, "test": 1200}, "episodes_per_scene": 3, "sampling": "last",
                   "last_steps": 4},
    "smoke": {"maps": {"train": 24, "val": 8, "test": 8}, "sim": {"steps": 4}, "episodes_per_scene": 2,
              "episodes_per_shard": 2},
}


# Six key classes, each deciding one of six hidden classes: without the key, the hidden object is any of six.
CONTROL_BASE = {
    "generator": "control", "maps_per_shard": 100, "seed": 0, "mapping": {}, "blur": 0.2,
    "table": {"bed": "chest_of_drawers", "toilet": "bathtub", "sofa": "tv_monitor", "counter": "appliances",
              "fireplace": "seating", "gym_equipment": "shower"},
    "distractors": ["chair", "table", "cushion", "plant", "cabinet", "stool", "other", "clothes"],
    "min_distance": 20, "hidden_size": 12, "placement": "centre",
}

CONTROL = {
    # the benchmark (experiments/control.py): sized so that an M0 run at width 0.25 takes minutes on one core
    "control": {"maps": {"train": 1600, "val": 200, "test": 200}},
    # the harder rule: the hidden object sits at the key's point mirror, so where it is also comes from far away
    "control_mirror": {"maps": {"train": 1600, "val": 200, "test": 200}, "placement": "mirror"},
    # the benchmark with 10x the train maps (the first 1,600 and the val / test maps are control's): does
    # a net that memorises 1,600 maps' hidden classes learn the rule from more maps? (issue 31)
    "control_16k": {"maps": {"train": 16000, "val": 200, "test": 200}},
    "control_smoke": {"maps": {"train": 16, "val": 8, "test": 8}, "maps_per_shard": 8},
}


def get_config(name):
    if name in CONTROL:
        return {**CONTROL_BASE, **CONTROL[name], "name": name}
    if name not in PROTOCOLS:
        raise KeyError(f"unknown dataset protocol {name!r} (known: {', '.join([*PROTOCOLS, *CONTROL])})")
    protocol = {**BASE, **PROTOCOLS[name], "name": name}
    protocol["sim"] = {**BASE["sim"], **PROTOCOLS[name].get("sim", {})}
    protocol["mapping"] = {**BASE["mapping"], **PROTOCOLS[name].get("mapping", {})}
    return protocol
