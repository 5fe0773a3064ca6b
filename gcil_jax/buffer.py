"""Episode ring buffer on device with hindsight ("future") and expert relabeling.

Episodes are stored whole, ``(capacity, T + 1, dim)``, with their number of valid
transitions ``length`` (the horizon, or the first success + 1: episodes end at success).
Relabeling is an index draw in ``jnp``: for a transition ``t`` of an episode of length
``L``, the relabeled goal is the achieved goal of state ``t + k`` with ``k`` uniform in
``{1, ..., L - t}``, i.e. a state of the same episode strictly after ``t`` and never past
its end.  Rewards are *not* stored: they are recomputed at sampling time for whatever goal
the transition ends up with.  The same code serves the expert buffer (the
demonstrations), where relabeling is the paper's *expert relabeling*.
"""
from __future__ import annotations

from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
from flax import struct


class Episodes(NamedTuple):
    """A batch of whole episodes, leading axis = episode."""

    obs: jax.Array  # (N, T + 1, obs_dim)
    ag: jax.Array  # (N, T + 1, goal_dim) achieved goals
    actions: jax.Array  # (N, T, act_dim)
    goal: jax.Array  # (N, goal_dim) the episode's desired goal
    length: jax.Array  # (N,) valid transitions


class Transition(NamedTuple):
    obs: jax.Array
    action: jax.Array
    next_obs: jax.Array
    ag: jax.Array
    next_ag: jax.Array
    goal: jax.Array
    relabeled: jax.Array
    t: jax.Array | None = None  # the step within its episode (what the authors' stored flags depended on)


@struct.dataclass
class EpisodeBuffer:
    obs: jax.Array
    ag: jax.Array
    actions: jax.Array
    goal: jax.Array
    length: jax.Array
    ptr: jax.Array
    size: jax.Array

    @property
    def capacity(self) -> int:
        return self.obs.shape[0]


def init(capacity: int, horizon: int, obs_dim: int, goal_dim: int, act_dim: int) -> EpisodeBuffer:
    """An empty buffer of ``capacity`` episodes of ``horizon`` steps."""
    z = jnp.zeros
    return EpisodeBuffer(
        obs=z((capacity, horizon + 1, obs_dim), jnp.float32),
        ag=z((capacity, horizon + 1, goal_dim), jnp.float32),
        actions=z((capacity, horizon, act_dim), jnp.float32),
        goal=z((capacity, goal_dim), jnp.float32),
        length=z((capacity,), jnp.int32),
        ptr=jnp.zeros((), jnp.int32),
        size=jnp.zeros((), jnp.int32),
    )


def nbytes(buf: EpisodeBuffer) -> int:
    return sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(buf))


def add(buf: EpisodeBuffer, eps: Episodes) -> EpisodeBuffer:
    """Write ``N`` episodes at the ring position (oldest overwritten first)."""
    n = eps.obs.shape[0]
    chex.assert_equal_shape_suffix([buf.obs, eps.obs], 2)
    assert n <= buf.capacity, f"cannot add {n} episodes to a buffer of {buf.capacity}"
    idx = (buf.ptr + jnp.arange(n)) % buf.capacity
    return buf.replace(
        obs=buf.obs.at[idx].set(eps.obs),
        ag=buf.ag.at[idx].set(eps.ag),
        actions=buf.actions.at[idx].set(eps.actions),
        goal=buf.goal.at[idx].set(eps.goal),
        length=buf.length.at[idx].set(eps.length.astype(jnp.int32)),
        ptr=(buf.ptr + n) % buf.capacity,
        size=jnp.minimum(buf.size + n, buf.capacity),
    )


def from_episodes(eps: Episodes) -> EpisodeBuffer:
    """A full buffer holding exactly ``eps`` (used for the demonstrations)."""
    n = eps.obs.shape[0]
    return EpisodeBuffer(obs=eps.obs, ag=eps.ag, actions=eps.actions, goal=eps.goal,
                         length=eps.length.astype(jnp.int32), ptr=jnp.zeros((), jnp.int32),
                         size=jnp.asarray(n, jnp.int32))


def draw_indices(buf: EpisodeBuffer, key: jax.Array, batch_size: int, relabel_p: float | jax.Array):
    """Draw ``(episode, t, future state index, relabel?)`` for a batch.

    ``t`` is uniform over all stored transitions (inverse CDF over episode lengths); the
    future index is ``t + k`` with ``k`` uniform in ``{1, ..., L - t}``.
    """
    k_t, k_off, k_rel = jax.random.split(key, 3)
    valid = jnp.arange(buf.capacity) < buf.size
    lengths = jnp.where(valid, buf.length, 0)
    cum = jnp.cumsum(lengths)
    total = cum[-1]
    flat = jnp.minimum((jax.random.uniform(k_t, (batch_size,)) * total).astype(jnp.int32), total - 1)
    ep = jnp.minimum(jnp.searchsorted(cum, flat, side="right").astype(jnp.int32), buf.capacity - 1)
    t = flat - (cum[ep] - lengths[ep])
    span = lengths[ep] - t
    off = 1 + jnp.minimum((jax.random.uniform(k_off, (batch_size,)) * span).astype(jnp.int32), span - 1)
    relabel = jax.random.uniform(k_rel, (batch_size,)) < relabel_p
    return ep, t, t + off, relabel


def _gather(buf: EpisodeBuffer, ep, t, goal, relabel) -> Transition:
    return Transition(obs=buf.obs[ep, t], action=buf.actions[ep, t], next_obs=buf.obs[ep, t + 1], ag=buf.ag[ep, t],
                      next_ag=buf.ag[ep, t + 1], goal=goal, relabeled=relabel, t=t)


def _goals(buf: EpisodeBuffer, ep, fut, relabel):
    return jnp.where(relabel[:, None], buf.ag[ep, fut], buf.goal[ep])


def sample(buf: EpisodeBuffer, key: jax.Array, batch_size: int, relabel_p: float | jax.Array) -> Transition:
    """Sample transitions uniformly over all stored transitions and relabel each goal with
    probability ``relabel_p`` to a future achieved goal of the same episode."""
    ep, t, fut, relabel = draw_indices(buf, key, batch_size, relabel_p)
    return _gather(buf, ep, t, _goals(buf, ep, fut, relabel), relabel)


def sample_steps(buf: EpisodeBuffer, key: jax.Array, batch_size: int, relabel_p: float | jax.Array,
                 n: int) -> tuple[Transition, jax.Array]:
    """:func:`sample`'s draw (the same key gives the same first transitions and goals) with the
    ``n - 1`` transitions that follow each in its episode, for n-step returns: fields ``(B, n, ...)``
    under the sampled goal, and ``valid`` ``(B, n)``, false past the episode's last transition
    (those rows repeat the last one)."""
    ep, t, fut, relabel = draw_indices(buf, key, batch_size, relabel_p)
    goal = _goals(buf, ep, fut, relabel)
    length = buf.length[ep][:, None]
    tk = t[:, None] + jnp.arange(n)
    valid = tk < length
    tk = jnp.minimum(tk, jnp.maximum(length - 1, 0))
    steps = _gather(buf, ep[:, None], tk, jnp.broadcast_to(goal[:, None], (batch_size, n, goal.shape[-1])),
                    jnp.broadcast_to(relabel[:, None], (batch_size, n)))
    return steps, valid
