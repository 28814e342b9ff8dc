"""Relationship reasoning over the pixel nodes of a feature map (RSMPNet Sec. 3.2-3.3, DESIGN.md 5),
exact and without N x N matrices (N = h w):

- `propagate`: spatial_propagate (separable Manhattan softmax), semantic_propagate (class-pooled by
  node type, dot_product_attention, or blocked online softmax with a flash-attention backward pass).
- `relation`: relation_bce, the semantic relationship loss L_A in closed / blocked form.
- `pooling`: the partial map M_p and labels at a block's resolution (majority, majority_uniform,
  average, or the authors' soft_max).
- `reasoning`: SeGRM, SpGRM and the Relationship Reasoning Layer (parallel or sequential) as
  UNet block hooks.
- `dense`: the N x N formulas, the slow references of tests and benchmarks.
"""
