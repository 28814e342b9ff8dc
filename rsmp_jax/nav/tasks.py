"""The closed-loop tasks of the paper's experiments, as `closed_loop.Task`s with seeded start jitter.

    table4_tasks(building, cfg, seeds)    the nine corridor starts of Table 4 (one per SRM pose state)
    figure10_tasks(building, cfg, seeds)  Room 1 -> 2 -> 3 -> 4 from Room 1's doorway aisle

Poses are (x, y, yaw) in the building's world frame, metres and radians; `cfg` is
experiments/nav.py get_config(name).
"""

import numpy as np

from rsmp_jax.nav import building as bld
from rsmp_jax.nav import closed_loop, regions
from rsmp_jax.nav.regions import SRM_NAMES


def table4_tasks(b: bld.Building, cfg: dict, seeds: int, room: int = None, seed: int = None) -> list:
    """The nine corridor starts of Table 4 (Table 1 states), facing along the corridor towards the
    target room's door (default runs.table4_room), `approach` m away; start jitter and actuation
    noise from `seed` (default runs.seed, the test seeds: never used while developing)."""
    run = cfg["runs"]
    target = b.room(run["table4_room"] if room is None else room)
    seed = run["seed"] if seed is None else seed
    lane = b.corridor
    x0, x1 = lane.start[0] + 0.5, lane.end[0] - 0.5
    from_east = (x1 - target.door_x) >= (target.door_x - x0)
    x = min(target.door_x + run["approach"], x1) if from_east else max(target.door_x - run["approach"], x0)
    d_yaw = np.pi if from_east else 0.0
    normal_y = -1.0 if from_east else 1.0  # the robot's left, in world y
    tasks = []
    for state in SRM_NAMES:
        e = {"L": run["offset"], "C": 0.0, "R": -run["offset"]}[state[1]]
        phi = {"L": np.deg2rad(run["yaw_deg"]), "C": 0.0, "R": -np.deg2rad(run["yaw_deg"])}[state[3]]
        for s in range(seeds):
            rng = np.random.default_rng([seed, s, SRM_NAMES.index(state)])
            jx, jy = rng.normal(0, cfg["start_jitter"]["xy"], 2)
            jyaw = rng.normal(0, np.deg2rad(cfg["start_jitter"]["yaw_deg"]))
            pose = (x + jx, lane.start[1] + normal_y * e + jy, regions.wrap(d_yaw + phi + jyaw))
            tasks.append(closed_loop.Task(state, tuple(map(float, pose)), (target.aisle_a.name,), int(rng.integers(1 << 31))))
    return tasks


def figure10_tasks(b: bld.Building, cfg: dict, seeds: int) -> list:
    """Room 1 -> 2 -> 3 -> 4: start in Room 1's doorway aisle facing the corridor (seeds from runs.seed)."""
    r1 = b.room(1)
    tasks = []
    for s in range(seeds):
        rng = np.random.default_rng([cfg["runs"]["seed"], s, 99])
        jx, jy = rng.normal(0, cfg["start_jitter"]["xy"], 2)
        jyaw = rng.normal(0, np.deg2rad(cfg["start_jitter"]["yaw_deg"]))
        y = r1.door_y + r1.side * cfg["runs"]["room_start_depth"]
        pose = (r1.door_x + jx, y + jy, float(regions.wrap(-r1.side * np.pi / 2 + jyaw)))
        tasks.append(closed_loop.Task("R1->R2->R3->R4", tuple(map(float, pose)),
                                      tuple(b.room(k).aisle_a.name for k in (2, 3, 4)), int(rng.integers(1 << 31))))
    return tasks
