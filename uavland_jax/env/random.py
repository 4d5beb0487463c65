"""Cheap counter-based random numbers for the hot env step.

`jax.random`'s threefry costs several times a whole point-mass step on CPU. Inside the step we
instead hash (per-env seed, step counter, stream index) with the lowbias32 integer hash (two
multiply-xorshift rounds, Wellons' hash-prospector), which vectorises to a few instructions per
number. The seed itself comes from `jax.random` once per episode, so runs stay reproducible from
one PRNG key, and no two envs or steps share a stream.
"""

import jax
import jax.numpy as jnp

_GOLDEN = 0x9E3779B9


def hash32(x: jax.Array) -> jax.Array:
    """lowbias32: a bijective avalanche hash of uint32 values."""
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def uniforms(seed: jax.Array, counter: jax.Array, n: int, start: int = 0) -> jax.Array:
    """n independent U(0, 1) float32 draws for this (seed, counter), never exactly 0 or 1: draws
    start to start + n of the stream (each draw is hashed alone, so a part costs only its own)."""
    base = hash32(jnp.asarray(seed, jnp.uint32) ^ (jnp.asarray(counter, jnp.uint32) * jnp.uint32(_GOLDEN)))
    bits = hash32(base + jnp.arange(start, start + n, dtype=jnp.uint32))
    # 23 bits plus a half step keep u in [2^-24, 1 - 2^-24], so normal() stays finite.
    return ((bits >> 9).astype(jnp.float32) + 0.5) * jnp.float32(2.0**-23)


def normal(u: jax.Array) -> jax.Array:
    """Standard normal draws from U(0, 1) draws, by the inverse CDF."""
    return jnp.sqrt(jnp.float32(2.0)) * jax.scipy.special.erfinv(2.0 * u - 1.0)


def seed_from_key(key: jax.Array) -> jax.Array:
    """One uint32 seed from a jax PRNG key (the only threefry call of an episode)."""
    return jax.random.bits(key, (), jnp.uint32)
