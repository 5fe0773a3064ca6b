"""Evaluation: rollouts of the policy on the task's evaluation goals, coverage and its companions."""
from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from gcil_jax.envs.base import GoalEnv
from gcil_jax.config import Config
from gcil_jax.demos import collect_episodes
from gcil_jax.learner import Learner, act
from gcil_jax.losses import Nets


class Evaluation(NamedTuple):  # each over a learner with a leading seed axis (vmapped inside)
    goals: Callable  # -> (S, n_eval) reached?
    coverage: Callable  # -> (S,) coverage
    metrics: Callable  # -> {"coverage": (S,), ...}
    demo_q: Callable  # single-seed learner -> the critic at the demos' transitions (dict)


def make_evaluation(cfg: Config, env: GoalEnv, nets: Nets) -> Evaluation:
    goals = env.eval_goals()
    coverage_test = getattr(env, "coverage_success", env.is_success)  # e.g. block pusher: block only
    short = getattr(env, "authors_eval_steps", None)
    critic_on_demos = cfg.uses_env and (cfg.expert_replay_on or cfg.uses_bc)  # a critic, and demos with actions
    T = env.horizon

    def policy(learner, o, g, k):
        a = act(nets, learner, o, g)
        if cfg.eval_noise > 0:
            a = jnp.clip(a + cfg.eval_noise * jax.random.normal(k, a.shape), -1.0, 1.0)
        return a

    def rollouts(learner: Learner, key, also_fn=None):
        """Rollouts on the evaluation goals: (episodes, coverage flags[, ``also_fn`` flags])."""
        return collect_episodes(env, lambda o, g, k: policy(learner, o, g, k), key, goals.shape[0],
                                goals, coverage_test, also_fn)

    def keys(learner):
        return jax.vmap(lambda k: jax.random.fold_in(k, 7))(learner.key)

    def reached(learner):
        return jax.vmap(lambda l, k: rollouts(l, k)[1])(learner, keys(learner))

    def coverage(learner):
        return jnp.mean(reached(learner).astype(jnp.float32), axis=-1)

    def demo_q(learner):
        """At the demos' transitions (the stored span): the share where the critic values the
        policy's action above the expert's own (``prefers_policy``), the mean Q(s, a_expert) -
        Q(s, pi(s)) (``gap``), both means, and the mean distance between the two actions."""
        ex = learner.expert
        valid = (jnp.arange(T)[None, :] < ex.length[:, None]).astype(jnp.float32)
        goal = jnp.broadcast_to(ex.goal[:, None], ex.actions.shape[:2] + ex.goal.shape[-1:])
        o, g = learner.norm(ex.obs[:, :-1], goal, nets.norm_clip)
        q_e = nets.critic(learner.critic, o, g, ex.actions)
        pi = nets.actor(learner.actor, o, g)
        q_pi = nets.critic(learner.critic, o, g, pi)
        mean = lambda x: jnp.sum(x * valid) / jnp.maximum(jnp.sum(valid), 1.0)  # noqa: E731
        return {"prefers_policy": mean((q_pi > q_e).astype(jnp.float32)), "gap": mean(q_e - q_pi),
                "q_expert": mean(q_e), "q_policy": mean(q_pi),
                "action_l2": mean(jnp.linalg.norm(pi - ex.actions, axis=-1))}

    def metrics(learner):
        """Per-seed evaluation metrics: ``coverage`` and, for tasks whose coverage reads part
        of the goal (block pusher: the block), ``goal_coverage``: the whole goal within the
        success threshold at some step, the paper's wording; for tasks whose authors
        evaluated fewer steps than the horizon (Pick & Place: 50), ``coverage_<steps>``:
        success within those first steps.  Runs with a critic and expert actions (expert replay,
        BC) add ``demo_q_prefers_policy`` and ``demo_q_gap`` (:func:`demo_q`): whether the critic
        is being exploited at the demos' states."""
        also = env.is_success if hasattr(env, "coverage_success") else None
        eps, succ, *full = jax.vmap(lambda l, k: rollouts(l, k, also))(learner, keys(learner))
        share = lambda flags: jnp.mean(flags.astype(jnp.float32), -1)  # noqa: E731
        out = {"coverage": share(succ)}
        if full:
            out["goal_coverage"] = share(full[0])
        if short is not None:
            out[f"coverage_{short}"] = share(succ & (eps.length <= short))  # length = first success + 1
        if critic_on_demos:
            dq = jax.vmap(demo_q)(learner)
            out["demo_q_prefers_policy"], out["demo_q_gap"] = dq["prefers_policy"], dq["gap"]
        return out

    return Evaluation(reached, coverage, metrics, demo_q)
