"""Actor, critic and the running observation/goal normaliser."""
from __future__ import annotations

from typing import Callable, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct


# weight initialisers by name (``--net-init`` / ``--disc-init``); biases start at zero.
# lecun: flax's default (lecun normal); glorot: Glorot/Xavier uniform (TF1's default, the
# authors' actor and critic); orthogonal: gain 1 (the authors' discriminator).
INITS: dict[str, Callable] = {"lecun": nn.initializers.lecun_normal(), "glorot": nn.initializers.glorot_uniform(),
                              "orthogonal": nn.initializers.orthogonal(1.0)}


class MLP(nn.Module):
    hidden: Sequence[int]
    out: int
    activation: Callable = nn.relu
    weight_init: str = "lecun"

    @nn.compact
    def __call__(self, x):
        k = INITS[self.weight_init]
        for h in self.hidden:
            x = self.activation(nn.Dense(h, kernel_init=k)(x))
        return nn.Dense(self.out, kernel_init=k)(x)


def fourier_features(x, octaves: int, period: float):
    """``x`` followed by ``sin(2 pi 2^k x / period)`` and ``cos`` of every entry for ``k < octaves``
    (``octaves`` 0: ``x`` unchanged).  On normalised inputs clipped to ``+-c`` a ``period`` of ``2c``
    makes the lowest octave span the whole range and the highest resolve ``2c / 2^octaves``."""
    if octaves == 0:
        return x
    freq = 2.0 * jnp.pi * 2.0 ** jnp.arange(octaves, dtype=x.dtype) / period
    z = (x[..., :, None] * freq).reshape(*x.shape[:-1], -1)
    return jnp.concatenate([x, jnp.sin(z), jnp.cos(z)], -1)


class Actor(nn.Module):
    """Deterministic policy pi(s, g) in [-1, 1]^act_dim (inputs already normalised; ``fourier``
    octaves of :func:`fourier_features` over ``period`` on observation and goal)."""

    hidden: Sequence[int]
    act_dim: int
    weight_init: str = "lecun"
    fourier: int = 0
    period: float = 10.0

    @nn.compact
    def __call__(self, obs, goal):
        x = fourier_features(jnp.concatenate([obs, goal], -1), self.fourier, self.period)
        return jnp.tanh(MLP(self.hidden, self.act_dim, weight_init=self.weight_init)(x))


class Critic(nn.Module):
    """Q(s, g, a) on already-normalised inputs, shape ``[...]`` (``fourier`` as the actor's, on
    observation and goal; the action enters as it is)."""

    hidden: Sequence[int]
    weight_init: str = "lecun"
    fourier: int = 0
    period: float = 10.0

    @nn.compact
    def __call__(self, obs, goal, action):
        x = fourier_features(jnp.concatenate([obs, goal], -1), self.fourier, self.period)
        return MLP(self.hidden, 1, weight_init=self.weight_init)(jnp.concatenate([x, action], -1))[..., 0]


class Discriminator(nn.Module):
    """Goal-conditioned discriminator logit D(x) on raw features x (tanh MLP, as in the
    authors' code); expert = real."""

    hidden: Sequence[int]
    weight_init: str = "lecun"

    @nn.compact
    def __call__(self, x):
        return MLP(self.hidden, 1, activation=nn.tanh, weight_init=self.weight_init)(x)[..., 0]


def disc_features(kind: str, obs, action, next_obs, goal):
    """The discriminator's input for ``--disc-input``: (s,g), (s,s',g) or (s,a,g).  Only
    the named fields are read, so the state-only variants never touch an action."""
    if kind == "sg":
        return jnp.concatenate([obs, goal], -1)
    if kind == "ssg":
        return jnp.concatenate([obs, next_obs, goal], -1)
    if kind == "sag":
        return jnp.concatenate([obs, action, goal], -1)
    raise ValueError(f"unknown discriminator input {kind!r}; choose from sg, ssg, sag")


@struct.dataclass
class RunningStats:
    """Running mean / variance (Chan et al. parallel update), float32."""

    mean: jax.Array
    var: jax.Array
    count: jax.Array

    @classmethod
    def create(cls, dim: int) -> "RunningStats":
        return cls(mean=jnp.zeros((dim,), jnp.float32), var=jnp.ones((dim,), jnp.float32),
                   count=jnp.asarray(1e-4, jnp.float32))

    def update(self, x: jax.Array, weight: jax.Array | None = None) -> "RunningStats":
        """Fold in rows of ``x`` (``[..., dim]``); ``weight`` weighs rows (0 masks one out)."""
        x = x.reshape(-1, x.shape[-1])
        w = jnp.ones(x.shape[:1], jnp.float32) if weight is None else weight.reshape(-1).astype(jnp.float32)
        n = jnp.maximum(w.sum(), 1e-8)
        m = (w[:, None] * x).sum(0) / n
        v = (w[:, None] * (x - m) ** 2).sum(0) / n
        tot = self.count + n
        delta = m - self.mean
        mean = self.mean + delta * n / tot
        var = (self.var * self.count + v * n + delta**2 * self.count * n / tot) / tot
        return RunningStats(mean=mean, var=var, count=tot)

    @property
    def std(self) -> jax.Array:
        return jnp.sqrt(jnp.maximum(self.var, 1e-4))

    def normalize(self, x: jax.Array, clip: float) -> jax.Array:
        return jnp.clip((x - self.mean) / self.std, -clip, clip)


@struct.dataclass
class Normalizer:
    """Running statistics of observations and goals.  With ``rel`` (the indices of the achieved
    goal in an observation, ``--goal-input relative``) the normalised goal also carries the goal
    minus the achieved goal, divided by the goal's running std: ``2 * goal_dim`` features."""

    obs: RunningStats
    goal: RunningStats
    rel: tuple[int, ...] = struct.field(pytree_node=False, default=())

    @classmethod
    def create(cls, obs_dim: int, goal_dim: int, rel: tuple[int, ...] = ()) -> "Normalizer":
        return cls(obs=RunningStats.create(obs_dim), goal=RunningStats.create(goal_dim), rel=tuple(rel))

    @property
    def goal_width(self) -> int:
        """The width of the normalised goal actor and critic take."""
        return self.goal.mean.shape[-1] * (2 if self.rel else 1)

    def __call__(self, obs, goal, clip: float):
        o, g = self.obs.normalize(obs, clip), self.goal.normalize(goal, clip)
        if self.rel:
            diff = (goal - obs[..., list(self.rel)]) / self.goal.std
            g = jnp.concatenate([g, jnp.clip(diff, -clip, clip)], -1)
        return o, g
