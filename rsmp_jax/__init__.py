"""rsmp-jax: relationship-guided semantic map prediction and visual semantic navigation in JAX.

Sub-packages follow the data flow: sim -> mapping -> data -> models (nn, graph) -> train -> eval,
plus nav for the second paper. Conventions (classes, frames, units) are in `rsmp_jax.classes`,
`rsmp_jax.frames` and docs/conventions.md.
"""

__version__ = "0.1.0"
