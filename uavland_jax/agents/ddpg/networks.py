"""Table 1's networks: actor FC1 (relu) -> FC2 (2, tanh); critic FC3 (relu) -> Q."""

import flax.linen as nn
import jax.numpy as jnp

# DDPG's small uniform init of the last layers keeps early actions and Q values near zero.
_last_layer_init = nn.initializers.uniform(scale=6e-3)


def _centred(init):
    def centred(key, shape, dtype=jnp.float32):
        return init(key, shape, dtype) - 3e-3
    return centred


class Actor(nn.Module):
    """Actor input -> horizontal action in [-1, 1]^action_size."""

    hidden: int = 30
    action_size: int = 2

    @nn.compact
    def __call__(self, x):
        x = nn.relu(nn.Dense(self.hidden, name="fc1")(x))
        return jnp.tanh(nn.Dense(self.action_size, kernel_init=_centred(_last_layer_init), name="fc2")(x))


class Critic(nn.Module):
    """(critic input, action) -> Q."""

    hidden: int = 30

    @nn.compact
    def __call__(self, x, action):
        x = nn.relu(nn.Dense(self.hidden, name="fc3")(jnp.concatenate([x, action], axis=-1)))
        return nn.Dense(1, kernel_init=_centred(_last_layer_init), name="q")(x)[..., 0]
