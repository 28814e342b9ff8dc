"""rsmp-jax: relationship-guided semantic map prediction and visual semantic navigation in JAX.

Sub-packages follow the data flow: sim -> mapping -> data -> nn -> graph -> models -> train -> eval
-> campaign, with nav (the second paper) beside eval; shared utilities sit at the root (errors, files,
configs, workers, classes, frames). Imports run only down this order (docs/conventions.md, checked
by tests/test_layers.py).
"""

__version__ = "0.1.0"
