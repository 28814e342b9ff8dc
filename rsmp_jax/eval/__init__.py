"""rsmp_jax.eval"""
