"""rsmp_jax.graph"""
