"""The semantic topology of section 2.2.2 (Figure 8) and the path with the fewest semantic regions.

Nodes are the semantic regions (PRM classes), edges the rotation recognition regions (3RM classes)
that connect them: RR_i3 leads from room i's aisle A into the corridor, RR_i1 and RR_i2 from the
corridor into aisle A (two parallel edges, by the direction of travel), L_i1 from A to B and L_i2
back. The graph is built from prior knowledge of the building only (which room is where along the
corridor), never from the robot's pose.

A `Plan` is the list of `Leg`s the robot executes: walk the lane of `region` until one of the
rotation regions in `expect` is recognised, then turn by `turn` (+1 left, -1 right, pi/2 each; a
dict from expected region name to its turn). The last leg has no expected region: walk until the
PRM recognises the goal region.
"""

from collections import deque
from dataclasses import dataclass

from rsmp_jax.errors import UserError
from rsmp_jax.nav.building import Building
from rsmp_jax.nav.regions import prm_names, rotation_regions


@dataclass(frozen=True)
class Graph:
    nodes: tuple                 # semantic region names
    edges: tuple                 # (src, dst, rotation region name)
    door_x: dict                 # room aisle-A name -> door position along the corridor (prior map knowledge)


@dataclass(frozen=True)
class Leg:
    region: str
    expect: dict                 # rotation region name -> turn (+1 left / -1 right); empty on the last leg


@dataclass(frozen=True)
class Plan:
    regions: tuple               # semantic regions visited, start first, goal last
    legs: tuple


def build_graph(b: Building) -> Graph:
    edges = tuple((r.src, r.dst, r.name) for r in rotation_regions(b))
    return Graph(prm_names(b), edges, {r.aisle_a.name: r.door_x for r in b.rooms})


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


def make_plan(b: Building, start: str, goal: str) -> Plan:
    """Regions and legs from start to goal. Leaving a room, the exit turn points along the corridor
    towards the goal door; entering, only the entrance region of that travel direction is expected
    (both, when the robot starts in the corridor and its direction is unknown)."""
    g = build_graph(b)
    path = fewest_regions_path(g, start, goal)
    regions = {r.name: r for r in rotation_regions(b)}
    legs = []
    for i, (src, dst) in enumerate(zip(path[:-1], path[1:])):
        names = [name for s, d, name in g.edges if (s, d) == (src, dst)]
        if dst == g.nodes[-1]:  # leaving a room into the corridor: turn towards the next door
            (name,) = names
            ahead = path[i + 2] if i + 2 < len(path) else None
            if ahead is None:
                raise UserError(f"task: goal {goal} is the corridor; give a room region as the goal")
            travel_east = g.door_x[ahead] > g.door_x[src]
            exit_heading = regions[name].heading  # +pi/2 facing north, -pi/2 facing south
            turn = -1 if (exit_heading > 0) == travel_east else 1
            legs.append(Leg(src, {name: turn}))
        elif src == g.nodes[-1]:  # corridor -> room: entrance region(s) of the travel direction
            came_from = path[i - 1] if i > 0 else None
            if came_from is not None:
                east = g.door_x[dst] > g.door_x[came_from]
                names = [n for n in names if (regions[n].heading == 0.0) == east]
            legs.append(Leg(src, {n: regions[n].turn for n in names}))
        else:
            legs.append(Leg(src, {n: regions[n].turn for n in names}))
    legs.append(Leg(goal, {}))
    return Plan(path, tuple(legs))
