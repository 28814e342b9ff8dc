"""rsmp_jax.nn"""
