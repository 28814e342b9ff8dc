"""Object-goal navigation with predicted maps (issue 33; docs/objectnav.md), configs by name.

    rsmp objectnav episodes --config experiments/objectnav.py:val    # the committed episode lists (val, test)
    rsmp objectnav episodes --config experiments/objectnav.py:test
    rsmp objectnav run --config experiments/objectnav.py:small --out data/objectnav/small   # `make objectnav`
    rsmp objectnav run --config experiments/objectnav.py:val --out data/objectnav/val       # settings chosen here
    rsmp objectnav run --config experiments/objectnav.py:test --out data/objectnav/test \
        --row m0=run:runs/cpu-m0-s0 --row m5=run:runs/cpu/cpu-m5-s0 \
        --row ensemble=ensemble:runs/cpu-m0-s0,runs/ens/cpu-m0-s1,runs/ens/cpu-m0-s2
    rsmp objectnav resume --out data/objectnav/test                                         # after a kill
    rsmp objectnav report --out data/objectnav/test --results experiments/results/objectnav/test

A config: `split` and `episodes` (the first N of the split's committed list, null = all), `rows`
({row name: spec}: "partial" = no prediction, frontier exploration; "oracle" = the true map;
"shipped" = the model in rsmp_jax/pretrained; "run:DIR" = a run directory's model;
"ensemble:DIR,DIR,..." = several, vmapped, uncertainty-driven goals), `rules` (the episode rules),
`agent` (the agent's settings, chosen on val episodes only; a config may give its own), `mapping` (MapConfig fields),
`episode_lists` (how the committed lists are sampled).
"""

RULES = dict(success_m=1.0, min_start_m=3.0, max_steps=250, agent_radius_m=0.18, forward_m=0.25, turn_deg=30)

# Settings of the agent (rsmp_jax.objectnav.agent, goals): chosen on val episodes (experiments/results/objectnav).
AGENT = dict(
    predict_every=10,        # k: steps between map predictions
    look_around=0,           # left turns at the start
    confirm_p=0.5,           # an observed cell is the target when its accumulated probability reaches this
    stop_m=0.8,              # stop when a seen target cell is this close (the rule's success_m is 1.0)
    goal_p=0.2,              # a predicted (unobserved) cell is a goal candidate from this score
    distance_weight=0.05,    # score lost per metre of path to a candidate
    uncertainty_weight=1.0,  # ensemble rows: score = mean + this * std of the target's probability (0.0 chosen
                             # on val: the *_uncertainty0 configs below; the test ensemble row uses it)
    suppress_m=1.0,          # predicted candidates this close to where the agent stood unseen are dropped
    give_up_after=20,        # decisions on a predicted goal without getting a canvas cell nearer: it is dropped
    occupied_observed=0.5,   # occupancy 1 - p(free) from which an observed cell is an obstacle
    occupied_predicted=0.7,  # ... a predicted (unobserved) cell
    inflate_m=0.2,           # obstacles grown by this for planning (agent radius 0.18 m)
    frontier_min_m=1.0,      # frontiers nearer than this are taken only when there is no other
    visited_m=1.0,           # cells this close to where the agent stood count as explored (the floor within
                             # ~1.25 m of the camera is never in view)
    lookahead_m=0.5,         # the path point the agent steers towards
)

MAPPING = dict(canvas_size=160)  # MapConfig defaults otherwise (64-cell egocentric maps of 0.1 m)
EPISODE_LISTS = dict(seed=0, val=dict(houses=60, per_house=2), test=dict(houses=100, per_house=5),
                     folder="experiments/results/objectnav/episodes")
# The tables' model rows are given by run directory (--row NAME=run:DIR), never as "shipped": the shipped
# model changes when a better one is installed (the val folders' "shipped_m5" rows are the cpu M5 seed 0,
# shipped until 2026-12-24: their run.json says so).
TABLE_ROWS = {"no_prediction": "partial", "oracle": "oracle"}

CONFIGS = {
    "small": dict(split="val", episodes=6, rows={**TABLE_ROWS, "shipped": "shipped"}),  # `make objectnav`: minutes
    "val": dict(split="val", episodes=None, rows=TABLE_ROWS),
    "test": dict(split="test", episodes=None, rows=TABLE_ROWS),
    "smoke": dict(split="val", episodes=1, rows={"oracle": "oracle"}),
    # the ensemble's uncertainty_weight at 0 (the members' mean alone), chosen on val over AGENT's 1.0: its rows
    # go in folders of their own (the agent settings are a folder's), compared by `rsmp objectnav report --with`
    **{f"{split}_uncertainty0": dict(split=split, episodes=None, rows={}, agent={**AGENT, "uncertainty_weight": 0.0})
       for split in ("val", "test")},
}


def get_config(name):
    if name not in CONFIGS:
        raise KeyError(f"unknown objectnav config {name!r} (known: {', '.join(CONFIGS)})")
    return {"name": name, "rules": RULES, "agent": AGENT, "mapping": MAPPING, "episode_lists": EPISODE_LISTS,
            **CONFIGS[name]}
