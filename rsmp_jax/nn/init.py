"""Weight initialisers: `init(key, shape, dtype=float32) -> array`, chosen by name in layer constructors.

Fans follow the layouts used in `rsmp_jax.nn`: dense kernels are (in, out), conv kernels are HWIO
(kh, kw, in, out), so fan_in = prod(shape[:-1]) and fan_out = prod(shape[:-2]) * shape[-1].

- `he_normal(mode)`: N(0, 2 / fan) (Kaiming, ReLU gain), mode "fan_in" or "fan_out"; torchvision's
  ResNet uses fan_out for its convolutions.
- `he_uniform(a)`: U(-b, b), b = sqrt(6 / ((1 + a^2) fan_in)); a = sqrt(5) is PyTorch's default
  for Conv2d/Linear kernels (the L2M decoder's convolutions keep that default).
- `glorot_uniform()`: U(-b, b), b = sqrt(6 / (fan_in + fan_out)).
- `normal(std)`, `zeros`, `ones`, `constant(c)`.
"""

import math

import jax
import jax.numpy as jnp


def fans(shape) -> tuple[int, int]:
    """(fan_in, fan_out) of a dense (in, out) or HWIO conv kernel shape."""
    if len(shape) < 2:
        raise ValueError(f"a kernel needs at least 2 dimensions, got shape {shape}")
    receptive = math.prod(shape[:-2])
    return receptive * shape[-2], receptive * shape[-1]


def he_normal(mode: str = "fan_in"):
    index = {"fan_in": 0, "fan_out": 1}[mode]

    def init(key, shape, dtype=jnp.float32):
        std = math.sqrt(2.0 / fans(shape)[index])
        return std * jax.random.normal(key, shape, dtype)

    return init


def he_uniform(a: float = 0.0):
    def init(key, shape, dtype=jnp.float32):
        bound = math.sqrt(6.0 / ((1.0 + a * a) * fans(shape)[0]))
        return jax.random.uniform(key, shape, dtype, -bound, bound)

    return init


def glorot_uniform():
    def init(key, shape, dtype=jnp.float32):
        fan_in, fan_out = fans(shape)
        bound = math.sqrt(6.0 / (fan_in + fan_out))
        return jax.random.uniform(key, shape, dtype, -bound, bound)

    return init


def normal(std: float):
    def init(key, shape, dtype=jnp.float32):
        return std * jax.random.normal(key, shape, dtype)

    return init


def constant(value: float):
    def init(key, shape, dtype=jnp.float32):
        del key
        return jnp.full(shape, value, dtype)

    return init


zeros = constant(0.0)
ones = constant(1.0)
