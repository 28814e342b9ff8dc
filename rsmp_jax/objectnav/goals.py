"""Where the agent goes next, read from its belief about the canvas (numpy, one step).

Inputs (canvas frame of rsmp_jax.objectnav.canvas, (S, S) cells of cell_m metres):
  free_p, target_p (S, S) the believed probabilities of free space and of the target; observed (S, S) bool (seen by the camera, or everything for
  the oracle); known (S, S) bool (observed or covered by a prediction: where occupancy is read);
  score (S, S) float or None (the target's predicted probability, plus the ensemble's uncertainty
  bonus, where a model row predicts); suppressed (S, S) bool (predicted goals visited in vain);
  explored (S, S) bool (observed, or near where the agent has been: the camera never sees the floor
  within ~1.25 m of itself, so that ring would stay a frontier for ever), which frontiers border.
`free_space(...)` -> (S, S) bool cells the planner may cross: known cells whose occupancy
  1 - p(free_space) reaches the observed / predicted threshold are obstacles, like cells where the
  agent bumped; obstacles are inflated by `inflate_m`; the agent's own cell is always free.
`choose_goal(...)` -> Goal: kind "stop" (a seen target within stop_m), "target" (go to a seen
  target), "predicted" (go to where the prediction puts it), "frontier" (the nearest boundary
  between seen free space and the unseen, at least frontier_min_m away) or "none"; `cell` the
  cell to plan to (geodesic distances `reach` from the agent, rsmp_jax.objectnav.geodesic), and
  `aim` the predicted target cell a "predicted" goal heads for. The `previous` goal is kept while it
  holds (a frontier still a frontier and farther than lookahead_m, a predicted cell still a candidate),
  so the agent does not dither between two goals as its map grows.
"""

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Goal:
    kind: str
    cell: tuple = None
    aim: tuple = None


def disc(radius_cells: float) -> np.ndarray:
    k = 2 * int(np.ceil(radius_cells - 1e-6)) + 1
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))


def distance_to(mask: np.ndarray, cell_m: float) -> np.ndarray:
    """(S, S) Euclidean metres from each cell centre to the nearest cell of `mask` (inf if empty)."""
    if not mask.any():
        return np.full(mask.shape, np.inf)
    return cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * cell_m


def free_space(free_p, observed, known, bumps, agent_cell, settings: dict, cell_m: float) -> np.ndarray:
    occupancy = 1.0 - free_p
    threshold = np.where(observed, settings["occupied_observed"], settings["occupied_predicted"])
    blocked = (known & (occupancy >= threshold)) | bumps
    blocked = cv2.dilate(blocked.astype(np.uint8), disc(settings["inflate_m"] / cell_m)) > 0
    blocked[agent_cell] = False
    return ~blocked


def frontier(free: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """Free seen cells with an unseen 4-neighbour."""
    unseen = cv2.dilate((~observed).astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))) > 0
    return free & observed & unseen


def nearest(reach: np.ndarray, mask: np.ndarray):
    """The cell of `mask` with the smallest finite reach, or None."""
    cost = np.where(mask, reach, np.inf)
    best = np.unravel_index(np.argmin(cost), cost.shape)
    return tuple(int(i) for i in best) if np.isfinite(cost[best]) else None


def choose_goal(target_p, observed, score, suppressed, free, reach, agent_cell, settings: dict, cell_m: float,
                previous: Goal = Goal("none"), explored=None) -> Goal:
    stop_m = settings["stop_m"]
    seen_target = observed & (target_p >= settings["confirm_p"])
    if seen_target.any():
        to_target = distance_to(seen_target, cell_m)
        if to_target[agent_cell] <= stop_m:
            return Goal("stop")
        cell = nearest(reach, free & (to_target <= stop_m))
        if cell is not None:
            return Goal("target", cell)
    if score is not None:
        candidates = (score >= settings["goal_p"]) & ~observed & ~suppressed
        if previous.kind == "predicted" and candidates[previous.aim]:  # keep heading for it while it stands
            candidates = np.zeros_like(candidates)
            candidates[previous.aim] = True
        if candidates.any():
            # reach of a candidate: the nearest free cell within stop_m of it (a min filter of reach)
            near = cv2.erode(np.where(np.isfinite(reach), reach, 1e9).astype(np.float32), disc(stop_m / cell_m))
            value = np.where(candidates & (near < 1e9), score - settings["distance_weight"] * near, -np.inf)
            aim = np.unravel_index(np.argmax(value), value.shape)
            if np.isfinite(value[aim]):
                zone = np.zeros_like(free)
                zone[aim] = True
                cell = nearest(reach, free & (distance_to(zone, cell_m) <= stop_m))
                if cell is not None:
                    return Goal("predicted", cell, tuple(int(i) for i in aim))
    edge = frontier(free, observed if explored is None else explored)
    if previous.kind == "frontier" and edge[previous.cell] and settings["lookahead_m"] <= reach[previous.cell] < np.inf:
        return previous  # keep going to the frontier chosen before while it is one (no dithering between two)
    cell = nearest(reach, edge & (reach >= settings["frontier_min_m"])) or nearest(reach, edge)
    return Goal("frontier", cell) if cell is not None else Goal("none")
