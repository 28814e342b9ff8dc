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


def get_config(name):
    if name not in PROTOCOLS:
        raise KeyError(f"unknown dataset protocol {name!r} (known: {', '.join(PROTOCOLS)})")
    protocol = {**BASE, **PROTOCOLS[name], "name": name}
    protocol["sim"] = {**BASE["sim"], **PROTOCOLS[name].get("sim", {})}
    protocol["mapping"] = {**BASE["mapping"], **PROTOCOLS[name].get("mapping", {})}
    return protocol
