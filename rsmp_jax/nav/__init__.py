"""rsmp_jax.nav"""
