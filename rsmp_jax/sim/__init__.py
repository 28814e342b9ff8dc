"""rsmp_jax.sim"""
