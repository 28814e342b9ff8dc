"""rsmp_jax.mapping: depth + semantic frames + poses -> accumulated egocentric semantic maps.

Modules, in data-flow order (each opens with its contract): `config` (MapConfig, the defaults),
`projection` (depth -> points -> cells), `pooling` (cells + labels -> per-cell distributions),
`registration` (warps between egocentric frames), `bayes` (normalised products over time),
`accumulator` (the init/step process and whole episodes), `ground_truth` (scene-map crops),
`episodes` (numpy Episodes in, numpy maps out), `reference` (slow per-cell numpy twins for tests and
benchmarks). MCAP recordings -> maps (`rsmp accumulate`) and the dataset build are rsmp_jax.data's.
See docs/mapping.md.
"""

import importlib

_EXPORTS = {"bayes_accumulate": "rsmp_jax.mapping.bayes", "MapConfig": "rsmp_jax.mapping.config"}
__all__ = sorted(_EXPORTS)


def __getattr__(name):
    # Lazy, so that importing the package (e.g. for MapConfig's defaults) does not import jax.
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
