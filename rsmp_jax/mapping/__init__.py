"""rsmp_jax.mapping"""
