"""rsmp_jax.data"""
