"""rsmp_jax.objectnav: object-goal navigation in the simulated houses with predicted maps (issue 33).

Modules, in data-flow order (each opens with its contract): `geodesic` (shortest-path distances on a
grid), `episodes` (the episode rules, sampling and the committed episode list), `canvas` (the agent's
map canvas: accumulation, pasted predictions, the oracle's true map), `predictors` (map predictors:
one model or a vmapped ensemble), `goals` (where to go: a seen target, a predicted one, a frontier),
`agent` (one episode in closed loop), `metrics` (success, SPL, summaries), `runner` (an output folder
of rows x episodes, resumable), `report` (tables and figures). See docs/objectnav.md.
"""
