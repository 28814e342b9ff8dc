"""The semantic topology of section 2.2.2 (Figure 8) and the path with the fewest semantic regions.

Nodes are the semantic regions (PRM classes), edges the rotation recognition regions (3RM classes)
that connect them: RR_i3 leads from room i's aisle A into the corridor, RR_i1 and RR_i2 from the
corridor into aisle A (two parallel edges, by the direction of travel), L_i1 from A to B and L_i2
back. The graph is built from prior knowledge of the building only (which room is where along the
corridor), never from the robot's pose.

The same graph can come from a user's building/topology file (JSON, `load_topology`; the built-in
building's own file: `topology_json(build_graph(b))`, written by `rsmp nav topology`):

    {"corridor": "C",
     "regions": ["R1A", "R1B", ..., "C"],      # the semantic regions = the PRM classes, in class order
     "doors": [{"room": "R1A", "along_m": 12.3, "side": "right"}, ...],
     "corners": [{"from": "R1A", "to": "R1B", "turn": "left"}, ...]}

`doors` in 3RM class order (door k gives RR{k}1, RR{k}2, RR{k}3): "room" is the room region the
door opens into, "along_m" the door's position along the corridor (metres, any origin:
only their order and differences matter), "side" which side of the corridor the door is on when
walking towards larger along_m. `corners` (corner k gives L{k}1 from -> to and L{k}2 back) say
which way the robot turns at the end of region "from" into region "to". With the paper's 3RM
classes (rrm_names) the file's regions are exactly the heads' class names.

A `Plan` is the list of `Leg`s the robot executes: walk the lane of `region` until one of the
rotation regions in `expect` is recognised, then turn by `turn` (+1 left, -1 right, pi/2 each; a
dict from expected region name to its turn). The last leg has no expected region: walk until the
PRM recognises the goal region.
"""

import json
import math
from collections import deque
from dataclasses import dataclass

from rsmp_jax.errors import UserError
from rsmp_jax.nav.building import Building
from rsmp_jax.nav.regions import NONE, prm_names, rotation_regions


@dataclass(frozen=True)
class Graph:
    nodes: tuple                 # semantic region names
    edges: tuple                 # (src, dst, rotation region name)
    door_x: dict                 # room aisle-A name -> door position along the corridor (prior map knowledge)
    rotation: dict               # rotation region name -> (heading rad: 0 = along the corridor, turn +1 left / -1 right / 0 exit)


@dataclass(frozen=True)
class Leg:
    region: str
    expect: dict                 # rotation region name -> turn (+1 left / -1 right); empty on the last leg


@dataclass(frozen=True)
class Plan:
    regions: tuple               # semantic regions visited, start first, goal last
    legs: tuple


def build_graph(b: Building) -> Graph:
    regions = rotation_regions(b)
    return Graph(prm_names(b), tuple((r.src, r.dst, r.name) for r in regions), {r.aisle_a.name: r.door_x for r in b.rooms},
                 {r.name: (r.heading, r.turn) for r in regions})


SIDES = {"left": 1, "right": -1}
TURNS = {"left": 1, "right": -1}


def graph_from_spec(spec: dict, where: str = "topology") -> Graph:
    """A topology dict (the file format above) -> Graph; a bad key or value is a UserError naming it."""
    def get(obj, key, ctx):
        if not isinstance(obj, dict) or key not in obj:
            raise UserError(f"{where}: {ctx} needs key {key!r}")
        return obj[key]

    corridor, nodes = get(spec, "corridor", "the file"), list(get(spec, "regions", "the file"))
    if corridor not in nodes or nodes[-1] != corridor:
        raise UserError(f"{where}: regions must end with the corridor {corridor!r} (got {nodes})")
    edges, door_x, rotation = [], {}, {}
    for k, door in enumerate(get(spec, "doors", "the file"), 1):
        room, side = get(door, "room", f"doors[{k - 1}]"), get(door, "side", f"doors[{k - 1}]")
        if room not in nodes or room == corridor:
            raise UserError(f"{where}: doors[{k - 1}].room {room!r} is not a room region of {nodes}")
        if side not in SIDES:
            raise UserError(f"{where}: doors[{k - 1}].side {side!r} must be 'left' or 'right'")
        door_x[room] = float(get(door, "along_m", f"doors[{k - 1}]"))
        s = SIDES[side]
        for j, (src, dst, heading, turn) in enumerate(((corridor, room, 0.0, s), (corridor, room, math.pi, -s),
                                                        (room, corridor, -s * math.pi / 2, 0)), 1):
            edges.append((src, dst, f"RR{k}{j}"))
            rotation[f"RR{k}{j}"] = (heading, turn)
    for k, corner in enumerate(spec.get("corners", []), 1):
        src, dst, turn = (get(corner, key, f"corners[{k - 1}]") for key in ("from", "to", "turn"))
        for name in (src, dst):
            if name not in nodes or name == corridor:
                raise UserError(f"{where}: corners[{k - 1}] region {name!r} is not a room region of {nodes}")
        if turn not in TURNS:
            raise UserError(f"{where}: corners[{k - 1}].turn {turn!r} must be 'left' or 'right'")
        edges += [(src, dst, f"L{k}1"), (dst, src, f"L{k}2")]
        rotation[f"L{k}1"], rotation[f"L{k}2"] = (0.0, TURNS[turn]), (math.pi, -TURNS[turn])
    return Graph(tuple(nodes), tuple(edges), door_x, rotation)


def load_topology(path: str) -> Graph:
    """A user's building/topology JSON file -> Graph (see the module docstring)."""
    try:
        with open(path) as f:
            spec = json.load(f)
    except (OSError, ValueError) as err:
        raise UserError(f"{path}: not a readable topology JSON file ({err})") from None
    return graph_from_spec(spec, path)


def topology_json(g: Graph) -> str:
    """Graph -> the topology file's text (the inverse of graph_from_spec for graphs of this module)."""
    doors, corners = [], []
    for src, dst, name in g.edges:
        if name.endswith("1") and name.startswith("RR"):
            doors.append({"room": dst, "along_m": round(g.door_x[dst], 3),
                          "side": "left" if g.rotation[name][1] > 0 else "right"})
        elif name.startswith("L") and name.endswith("1"):
            corners.append({"from": src, "to": dst, "turn": "left" if g.rotation[name][1] > 0 else "right"})
    return json.dumps({"corridor": g.nodes[-1], "regions": list(g.nodes), "doors": doors, "corners": corners}, indent=1) + "\n"


def rrm_class_names(g: Graph) -> tuple:
    """The 3RM classes a graph implies: its rotation regions in order, then "none"."""
    return tuple(name for _, _, name in g.edges if name.startswith("RR")) + \
        tuple(name for _, _, name in g.edges if name.startswith("L")) + (NONE,)


def fewest_regions_path(g: Graph, start: str, goal: str) -> tuple:
    """Breadth-first search: the node sequence from start to goal through the fewest regions."""
    for name in (start, goal):
        if name not in g.nodes:
            raise UserError(f"task: unknown region {name!r} (known: {', '.join(g.nodes)})")
    parent, queue = {start: None}, deque([start])
    while queue:
        node = queue.popleft()
        if node == goal:
            break
        for src, dst, _ in g.edges:
            if src == node and dst not in parent:
                parent[dst] = node
                queue.append(dst)
    if goal not in parent:
        raise UserError(f"task: no path from {start} to {goal}")
    path, node = [], goal
    while node is not None:
        path.append(node)
        node = parent[node]
    return tuple(reversed(path))


def make_plan(g: Graph, start: str, goal: str) -> Plan:
    """Regions and legs from start to goal. Leaving a room, the exit turn points along the corridor
    towards the goal door; entering, only the entrance region of that travel direction is expected
    (both, when the robot starts in the corridor and its direction is unknown)."""
    path = fewest_regions_path(g, start, goal)
    legs = []
    for i, (src, dst) in enumerate(zip(path[:-1], path[1:])):
        names = [name for s, d, name in g.edges if (s, d) == (src, dst)]
        if dst == g.nodes[-1]:  # leaving a room into the corridor: turn towards the next door
            (name,) = names
            ahead = path[i + 2] if i + 2 < len(path) else None
            if ahead is None:
                raise UserError(f"task: goal {goal} is the corridor; give a room region as the goal")
            travel_east = g.door_x[ahead] > g.door_x[src]
            exit_heading = g.rotation[name][0]  # +pi/2 facing north, -pi/2 facing south
            turn = -1 if (exit_heading > 0) == travel_east else 1
            legs.append(Leg(src, {name: turn}))
        elif src == g.nodes[-1]:  # corridor -> room: entrance region(s) of the travel direction
            came_from = path[i - 1] if i > 0 else None
            if came_from is not None:
                east = g.door_x[dst] > g.door_x[came_from]
                names = [n for n in names if (g.rotation[n][0] == 0.0) == east]
            legs.append(Leg(src, {n: g.rotation[n][1] for n in names}))
        else:
            legs.append(Leg(src, {n: g.rotation[n][1] for n in names}))
    legs.append(Leg(goal, {}))
    return Plan(path, tuple(legs))
