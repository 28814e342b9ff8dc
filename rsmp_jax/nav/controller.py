"""The decision process of section 2.2.2 and the control strategies of Table 2, from images only.

The controller sees, each step, the three heads' class probabilities for the current camera image
(PRM over semantic regions, 3RM over rotation regions + none, SRM over the nine pose states) and
nothing else: no pose, odometry or map. Its memory is a frozen `ControllerState`.

    state = init(goal)                                        # goal: a semantic region name
    state, command = step(state, probs, names, plan_fn, cfg, t)  # plan_fn(start, goal) -> topology.Plan
                                                              # command: body (vx, vy, wz), m/s, rad/s

Modes: "localise" (the start region, unless the state knows it: `init(..., start=)`; the plan
follows: with `look_around` off, the PRM's majority over the first `localise` frames, standing
still; with it on, the robot turns once round in place and the region with the largest sum of PRM
probabilities over the turn's frames wins, the paper's PRM views being full circles too), "follow" (Table 2 on the SRM state; the
3RM must name an expected region of the current leg `confirm` frames in a row to start a turn: its
top class, or with `rrm_expected` the most probable of the leg's expected regions, counts only with
probability >= `rrm_min_prob`; with `rrm_window` = W > 1 that probability is first the sum of the
leg's last W frames' probabilities / W (fewer frames at a leg's start count as zeros), so a
single-frame spike counts less and a region that flickers over several frames more),
"turn" (rotate in place by pi/2 in the commanded direction, open
loop), "arrive" (the PRM has
named the goal `arrive_confirm` frames in a row on the last leg; walk `arrive_steps` more steps),
"done". `strategy(state_name, cfg)` is Table 2 alone.

Blocked-turn recovery (`bump_retry` = N > 0; not in the paper, 0 = off in CONTROL): the one signal
besides the images is a bumper bit, `bumped` = the last move was blocked. When a leg that began with
a turn has N blocked steps, that turn is taken as wrong (early or the wrong way, into the wall
beside a door; a brush against a door frame reads the same, experiments/results/nav/README.md, "Seventh run"): mode
"back" replays the leg's moves backwards (open loop, blocked moves without their translation) to
where it turned, turns back, returns to the leg before, walks `retry_walk` steps along it on
Table 2 alone without looking, then looks for the rotation region again.
"""

from collections import Counter
from dataclasses import dataclass, replace

import numpy as np

from rsmp_jax.errors import UserError
from rsmp_jax.nav.regions import NONE

STRATEGIES = {  # Table 2: pose state -> (turn, lateral move); turn +1 = left, lateral +1 = to the left
    "PLOR": (+1, -1),  # turn left and move to centre from left
    "PLOC": (0, -1),   # move to centre from left
    "PLOL": (-1, -1),  # turn right and move to centre from left
    "PCOR": (+1, 0),   # turn left
    "PCOC": (0, 0),    # move forward
    "PCOL": (-1, 0),   # turn right
    "PROR": (+1, +1),  # turn left and move to centre from right
    "PROC": (0, +1),   # move to centre from right
    "PROL": (-1, +1),  # turn right and move to centre from right
}


def strategy(pose_state: str, cfg: dict) -> np.ndarray:
    """Table 2: SRM state name -> body command (vx, vy, wz). Forward at full speed when centred,
    at `correct_forward` of it while correcting."""
    if pose_state not in STRATEGIES:
        raise UserError(f"controller: unknown pose state {pose_state!r}")
    turn, lateral = STRATEGIES[pose_state]
    forward = cfg["speed"] * (1.0 if (turn, lateral) == (0, 0) else cfg["correct_forward"])
    return np.array([forward, lateral * cfg["strafe"], turn * cfg["correct_rate"]])


@dataclass(frozen=True)
class ControllerState:
    goal: str
    start: str = ""              # a region the robot knows it stands in (it just arrived there): no localising
    plan: object = None          # topology.Plan once localised
    leg: int = 0
    mode: str = "localise"
    votes: tuple = ()            # PRM argmax names seen while localising
    tally: object = None         # sum of the PRM probability vectors seen while localising (look_around)
    streak: tuple = ("", 0)      # (name, consecutive frames) of the last 3RM / PRM detection
    recent: tuple = ()           # the current leg's last rrm_window 3RM probability vectors (rrm_window > 1)
    turn_left: float = 0.0       # rad of the current turn still to rotate (signed)
    last_turn: float = 0.0       # rad of the turn that began the current leg (0: it began otherwise)
    blocked: int = 0             # blocked steps on the current leg (bump_retry)
    moves: tuple = ()            # body commands (3,) of the current leg, translation zeroed where blocked (bump_retry)
    walk: int = 0                # steps still to walk on Table 2 alone before looking again (retry_walk)
    countdown: int = 0           # steps left in "arrive"
    events: tuple = ()           # (step, text) log of decisions, for the report


def init(goal: str, turn_first: float = 0.0, start: str = "") -> ControllerState:
    """A fresh controller for `goal`. `turn_first` (rad) rotates in place before localising: after
    arriving in a room facing into it, the next task first turns round (what the robot did, not
    where it is). `start`: the region the robot just arrived in (the previous goal), taken as the
    start region instead of the PRM's vote (control setting `relocalise` off)."""
    return ControllerState(goal, start=start, mode="turn" if turn_first else "localise", turn_left=float(turn_first))


def rotation_seen(p: np.ndarray, names, expect, cfg: dict) -> str:
    """The 3RM's detection on a leg that expects the rotation regions `expect`: its top class (or,
    with cfg["rrm_expected"], the most probable of `expect`) when that probability is at least
    cfg["rrm_min_prob"], else "none"."""
    names = list(names)
    k = max((names.index(n) for n in expect), key=lambda i: p[i]) if cfg["rrm_expected"] else int(np.argmax(p))
    return names[k] if p[k] >= cfg["rrm_min_prob"] else NONE


def _bump(streak, name):
    return (name, streak[1] + 1) if streak[0] == name else (name, 1)


def step(state: ControllerState, probs: dict, names: dict, plan_fn, cfg: dict, t: int = 0, bumped: bool = False):
    """One decision. probs: {"prm", "rrm", "srm"} numpy probability vectors; names: their class
    names; bumped: the last move was blocked (the bumper; read only with cfg["bump_retry"]).
    Returns (new state, body command (3,))."""
    prm = names["prm"][int(np.argmax(probs["prm"]))]
    srm = names["srm"][int(np.argmax(probs["srm"]))]
    zero = np.zeros(3)
    if state.mode == "localise":
        votes = state.votes + (prm,)
        tally = probs["prm"] if state.tally is None else state.tally + probs["prm"]
        if state.start:
            start = state.start
        elif cfg["look_around"]:
            left = 2 * np.pi if not state.votes else state.turn_left
            if left > 1e-9:  # one full turn in place; the last frame faces the first one's way again
                delta = min(cfg["turn_rate"] * cfg["dt"], left)
                return replace(state, votes=votes, tally=tally, turn_left=left - delta), np.array([0.0, 0.0, delta / cfg["dt"]])
            start = names["prm"][int(np.argmax(tally))]
        elif len(votes) < cfg["localise"]:
            return replace(state, votes=votes), zero
        else:
            start = Counter(votes).most_common(1)[0][0]
        plan = plan_fn(start, state.goal)
        mode = "arrive" if start == state.goal else "follow"
        return replace(state, plan=plan, votes=votes, mode=mode, countdown=cfg["arrive_steps"],
                       events=state.events + ((t, f"start region {start}: plan {'-'.join(plan.regions)}"),)), zero
    if state.mode == "turn":
        rate = cfg["turn_rate"] * cfg["dt"]
        delta = float(np.clip(state.turn_left, -rate, rate))
        left = state.turn_left - delta
        mode = ("follow" if state.plan is not None else "localise") if abs(left) < 1e-9 else "turn"
        return replace(state, turn_left=left, mode=mode, streak=("", 0), recent=()), np.array([0.0, 0.0, delta / cfg["dt"]])
    if state.mode == "arrive":
        if state.countdown <= 0:
            return replace(state, mode="done", events=state.events + ((t, "arrived"),)), zero
        return replace(state, countdown=state.countdown - 1), strategy(srm, cfg)
    if state.mode == "done":
        return state, zero
    if state.mode == "back":  # replay the failed leg's moves backwards, then undo the turn that began it
        if state.moves:
            return replace(state, moves=state.moves[:-1]), -state.moves[-1]
        return replace(state, leg=state.leg - 1, mode="turn", turn_left=-state.last_turn, last_turn=0.0, walk=cfg["retry_walk"]), zero
    recording = bool(cfg["bump_retry"] and state.last_turn)
    moves = state.moves
    if bumped and moves:  # the last move was blocked: it turned but did not translate
        moves = moves[:-1] + (moves[-1] * np.array([0.0, 0.0, 1.0]),)
    blocked = state.blocked + int(bumped)
    if recording and blocked >= cfg["bump_retry"]:
        return replace(state, mode="back", moves=moves, blocked=0, streak=("", 0), recent=(),
                       events=state.events + ((t, f"blocked {blocked} steps: back off, turn back, walk {cfg['retry_walk']} steps, look again"),)), zero
    go = lambda command, **changes: (replace(state, moves=moves + (command,) if recording else (), blocked=blocked, **changes), command)
    if state.walk > 0:
        return go(strategy(srm, cfg), walk=state.walk - 1)
    leg = state.plan.legs[state.leg]
    recent = state.recent
    if leg.expect:  # look for the rotation region that ends this leg
        recent = (recent + (np.asarray(probs["rrm"]),))[-cfg["rrm_window"]:] if cfg["rrm_window"] > 1 else ()
        rrm = rotation_seen(np.sum(recent, axis=0) / cfg["rrm_window"] if recent else probs["rrm"], names["rrm"], leg.expect, cfg)
        streak = _bump(state.streak, rrm) if rrm in leg.expect else ("", 0)
        if streak[1] >= cfg["confirm"]:
            turn = leg.expect[rrm] * np.pi / 2
            return replace(state, leg=state.leg + 1, mode="turn", turn_left=turn, last_turn=turn, blocked=0, moves=(), streak=("", 0), recent=(),
                           events=state.events + ((t, f"{rrm}: turn {'left' if turn > 0 else 'right'}"),)), zero
    else:  # last leg: walk until the PRM names the goal
        streak = _bump(state.streak, prm) if prm == state.goal else ("", 0)
        if streak[1] >= cfg["arrive_confirm"]:
            return replace(state, mode="arrive", countdown=cfg["arrive_steps"], streak=streak,
                           events=state.events + ((t, f"goal {prm} recognised"),)), strategy(srm, cfg)
    return go(strategy(srm, cfg), streak=streak, recent=recent)
