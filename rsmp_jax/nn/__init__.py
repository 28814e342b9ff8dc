"""Pure neural-network layers over named-dict pytrees, NHWC, in the manner of stax.

Two kinds of (init, apply) pairs (`rsmp_jax.nn.layers`):
- `Layer`: `out_shape, params = init(key, in_shape)`; `y = apply(params, x)`.
- `Module` (carries batch-norm running statistics explicitly):
  `out_shape, params, state = init(key, in_shape)`; `y, new_state = apply(params, state, x, train=...)`.
Shapes given to init are per example ((H, W, C) or (D,)); apply takes a batch.

Modules: `init` (initialisers), `layers` (conv2d, dense, max_pool, relu, lift, sequential),
`norm` (batch_norm, layer_norm, group_norm), `resize` (bilinear resize_bilinear, align_corners=True),
`resnet` (ResNet-18 stages), `unet` (L2M's ResNetUNet, with per-block hooks for the relationship
layers). Layers also has `BlockHook`, the type of those hooks.
"""
