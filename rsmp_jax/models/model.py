"""The Model record every variant builds (the contract is in rsmp_jax.models' docstring)."""

from typing import Callable, NamedTuple

from rsmp_jax.errors import UserError


class Model(NamedTuple):
    name: str
    config: dict      # the full config, defaults filled in
    trainable: bool   # False: init gives empty params and there is nothing to fit
    init: Callable    # (key, input_shape=(H, W, C)) -> (params, state)
    apply: Callable   # (params, state, maps, *, train) -> (logits (B,H,W,C) float32, new_state, aux)
    loss: Callable    # (params, state, batch, *, train) -> (loss, (new_state, metrics))


def check_input_shape(name: str, input_shape, num_classes: int, multiple: int = 1) -> tuple:
    """(H, W, C) with C == num_classes and H, W positive multiples of `multiple`, else UserError."""
    shape = tuple(int(n) for n in input_shape)
    if len(shape) != 3 or shape[2] != num_classes or min(shape) < 1:
        raise UserError(f"model {name}: input_shape {shape}: expected (H, W, {num_classes})")
    if shape[0] % multiple or shape[1] % multiple:
        raise UserError(f"model {name}: input_shape {shape}: H and W must be multiples of {multiple}")
    return shape


def check_maps(name: str, maps, num_classes: int) -> None:
    """Trace-time check that maps are (B, H, W, num_classes)."""
    if maps.ndim != 4 or maps.shape[-1] != num_classes:
        raise UserError(f"model {name}: maps of shape {tuple(maps.shape)}: expected (B, H, W, {num_classes})")
