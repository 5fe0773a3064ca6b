"""Demonstrations: scripted-expert rollouts and the ``.npz`` demo-file format.

A demo file holds ``states (n, T+1, obs_dim)``, ``actions (n, T, act_dim)``,
``goals (n, goal_dim)``, ``lengths (n,)`` (transitions up to and including the first
success), ``env`` and ``version``.  Rows past ``lengths[i]`` are padding.  Files are read
with ``allow_pickle=False`` and validated; every problem raises :class:`DemoFileError`
with a message naming the key and what is wrong.
"""
from __future__ import annotations

import dataclasses
import os

import jax
import jax.numpy as jnp
import numpy as np

from gcil_jax.envs.base import GoalEnv
from gcil_jax.buffer import Episodes


class DemoFileError(ValueError):
    """A demonstration file is missing, malformed or for another environment."""


def collect_episodes(env: GoalEnv, policy, key: jax.Array, n: int, goals: jax.Array | None = None,
                     success_fn=None, also_fn=None):
    """Roll out ``policy(obs, goal, key) -> action`` (batched over ``n`` envs) for one
    horizon.  Returns :class:`Episodes` (lengths cut at the first success) and the per
    episode success flag.  ``success_fn(achieved, goal)`` (default ``env.is_success``)
    decides success; evaluation passes the task's coverage test.  With ``also_fn`` (a second
    test of the same signature) a third value is returned: whether it held at any step."""
    success_fn = success_fn or env.is_success
    k_reset, k_act = jax.random.split(key)
    keys = jax.random.split(k_reset, n)
    s0 = jax.vmap(env.reset)(keys) if goals is None else jax.vmap(env.reset_to)(keys, goals)

    T = env.horizon

    def body(carry, k):
        s, first, also = carry
        a = policy(s.obs, s.goal, k)
        s2 = jax.vmap(env.step)(s, a)
        ag2 = env.achieved_goal(s2.obs)
        hit = success_fn(ag2, s2.goal)  # transition t reached the goal
        first = jnp.where((first == T) & hit, s.t, first)
        if also_fn is not None:
            also = also | also_fn(ag2, s2.goal)
        return (s2, first, also), (s2.obs, a)

    # The first success index is tracked inside the scan: a reduction over the stacked
    # trajectory next to its concatenation crashed XLA-CPU's compiler (jaxlib 0.9.2,
    # fusion emitters off, batch of 4).
    init = (s0, jnp.full((n,), T, jnp.int32), jnp.zeros((n,), bool))
    (_, first, also), (obs, act) = jax.lax.scan(body, init, jax.random.split(k_act, T))
    obs = jnp.concatenate([s0.obs[None], obs], 0).swapaxes(0, 1)  # (n, T+1, od)
    act = act.swapaxes(0, 1)
    ag = env.achieved_goal(obs)
    any_succ = first < T
    length = jnp.where(any_succ, first + 1, T).astype(jnp.int32)
    eps = Episodes(obs=obs, ag=ag, actions=act, goal=s0.goal, length=length)
    return (eps, any_succ) if also_fn is None else (eps, any_succ, also)


def full_length(eps: Episodes) -> Episodes:
    """``eps`` with every episode's whole horizon valid (``collect_episodes`` goes on stepping
    after a success, so the rows past each first success are the real continuation)."""
    return eps._replace(length=jnp.full_like(eps.length, eps.actions.shape[1]))


def sampled_part(eps: Episodes, full: bool, window: int) -> Episodes:
    """The part of each episode the learner samples from: all ``T`` steps when ``full`` (else up
    to the first success, as collected), then at most the first ``window`` steps (0: no cap)."""
    eps = full_length(eps) if full else eps
    if window > 0:
        eps = eps._replace(length=jnp.minimum(eps.length, window).astype(eps.length.dtype))
    return eps


# The paper's sub-optimal experts per task, (eps, sigma): REFERENCE.md.
SUBOPTIMAL = {"four_rooms": (0.4, 1.5), "block_pusher": (0.5, 0.3), "fetch_pick_and_place": (0.4, 0.2),
              "fetch_stack_two": (0.1, 0.0)}


def noisy_expert(env: GoalEnv, eps: float = 0.0, sigma: float = 0.0):
    """The scripted expert, batched; with probability ``eps`` a uniform random action,
    else the expert action plus ``N(0, sigma^2)``, clipped to ``[-1, 1]``."""

    def policy(obs, goal, key):
        a = jax.vmap(env.expert_action)(obs, goal)
        k1, k2, k3 = jax.random.split(key, 3)
        a = a + sigma * jax.random.normal(k1, a.shape)
        rand = jax.random.uniform(k2, a.shape, minval=-1.0, maxval=1.0)
        use_rand = jax.random.uniform(k3, a.shape[:1]) < eps
        return jnp.clip(jnp.where(use_rand[:, None], rand, a), -1.0, 1.0)

    return policy


def draw(env: GoalEnv, n: int, key: jax.Array, eps: float = 0.0, sigma: float = 0.0) -> Episodes:
    """``n`` expert demonstrations towards goals from the env's goal sampler (jittable)."""
    return collect_episodes(env, noisy_expert(env, eps, sigma), key, n)[0]


def generate(env: GoalEnv, n: int, seed: int = 0, eps: float = 0.0, sigma: float = 0.0) -> Episodes:
    """``n`` expert demonstrations towards goals from the env's goal sampler."""
    return jax.jit(lambda k: draw(env, n, k, eps, sigma))(jax.random.PRNGKey(seed))


def save(path: str, env: GoalEnv, demos: Episodes, include_actions: bool = True) -> None:
    arrays = dict(states=np.asarray(demos.obs), goals=np.asarray(demos.goal),
                  lengths=np.asarray(demos.length), env=np.asarray(env.name),
                  version=np.asarray(env.version))
    if include_actions:
        arrays["actions"] = np.asarray(demos.actions)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    write_arrays(path, arrays)


MINARI = "minari:"  # --demos minari:DATASET_ID


def save_minari(dataset_id: str, env: GoalEnv, demos: Episodes, author: str = "gcil-jax scripted expert") -> None:
    """``demos`` as a local Minari dataset (goal-env dict observations; reward = success) on
    the task's Gymnasium id."""
    import warnings

    import minari
    from minari.data_collector import EpisodeBuffer

    import gcil_jax

    gym_id = gcil_jax.GYM_IDS[env.name]
    gcil_jax.register_gymnasium()
    import gymnasium

    spec = gymnasium.spec(gym_id)
    spec = dataclasses.replace(spec, kwargs={**spec.kwargs, "version": env.version})
    obs, ag, goal = np.asarray(demos.obs), np.asarray(demos.ag), np.asarray(demos.goal)
    acts, lengths = np.asarray(demos.actions), np.asarray(demos.length)
    success = np.asarray(env.is_success(jnp.asarray(ag), jnp.asarray(goal)[:, None]))  # (n, T + 1)
    buffers = []
    for i, L in enumerate(lengths.tolist()):
        r = success[i, 1: L + 1].astype(np.float64)
        buffers.append(EpisodeBuffer(
            id=i, observations={"observation": obs[i, : L + 1], "achieved_goal": ag[i, : L + 1],
                                "desired_goal": np.repeat(goal[i][None], L + 1, 0)},
            actions=acts[i, :L], rewards=r.tolist(), terminations=[False] * (L - 1) + [bool(r[-1])],
            truncations=[False] * (L - 1) + [not bool(r[-1])]))
    with warnings.catch_warnings():  # minari warns about metadata it leaves unset (code permalink, scores)
        warnings.simplefilter("ignore")
        try:
            minari.create_dataset_from_buffers(dataset_id, buffers, env=spec, algorithm_name=author,
                                                    author="gcil-jax", author_email="none",
                                                    code_permalink="none", data_format="hdf5",
                                                    description=f"{len(buffers)} {env.name} demonstrations "
                                                                f"(task version {env.version}) written by gcil-jax demos")
        except ValueError as e:  # a malformed or existing id
            raise DemoFileError(f"Minari dataset {dataset_id!r}: {' '.join(str(e).split())}") from None


def _read_minari(dataset_id: str, env: GoalEnv) -> dict[str, np.ndarray]:
    """A local Minari dataset of goal-env episodes as the arrays of a demo file."""
    try:
        import minari
    except ImportError:
        raise DemoFileError("--demos minari:...: Minari is not installed (pip install 'gcil-jax[minari]')") from None
    try:
        ds = minari.load_dataset(dataset_id)
    except Exception as e:  # noqa: BLE001  (not found, damaged, bad id)
        raise DemoFileError(f"Minari dataset {dataset_id!r} cannot be loaded ({' '.join(str(e).split())[:200]}); "
                            "list the local ones with `minari list local`, fetch one with `minari download ID`") from None
    spec = ds.spec.env_spec
    name = env.name
    if spec is not None:
        import gcil_jax

        by_id = {v: k for k, v in gcil_jax.GYM_IDS.items()}
        name = by_id.get(spec.id, spec.kwargs.get("task") if spec.kwargs else None) or spec.id
    T = env.horizon
    states, actions, goals, lengths = [], [], [], []
    for ep in ds.iterate_episodes():
        o = ep.observations
        if not isinstance(o, dict) or not {"observation", "desired_goal"} <= set(o):
            raise DemoFileError(f"Minari dataset {dataset_id!r}: episodes need goal-env dict observations "
                                "(observation, achieved_goal, desired_goal)")
        s, a = np.asarray(o["observation"]), np.asarray(ep.actions)
        L = len(a)
        if s.ndim != 2 or len(s) != L + 1 or not 1 <= L <= T:
            raise DemoFileError(f"Minari dataset {dataset_id!r}, episode {ep.id}: {L} steps and {len(s)} observations; "
                                f"{env.name} demos need 1 to {T} steps and one observation more")
        states.append(np.concatenate([s, np.repeat(s[-1:], T - L, 0)]))
        actions.append(np.concatenate([a, np.zeros((T - L,) + a.shape[1:], a.dtype)]) if a.ndim == 2 else a)
        goals.append(np.asarray(o["desired_goal"])[0])
        lengths.append(L)
    if not lengths:
        raise DemoFileError(f"Minari dataset {dataset_id!r} holds no episodes")
    data = {"states": np.stack(states), "goals": np.stack(goals), "lengths": np.asarray(lengths, np.int64),
            "env": np.asarray(name)}
    if all(a.ndim == 2 for a in actions):
        data["actions"] = np.stack(actions)
    if spec is not None and spec.kwargs and "version" in spec.kwargs:
        data["version"] = np.asarray(int(spec.kwargs["version"]))
    return data


def load(path: str, env: GoalEnv, require_actions: bool = True, what: str = "this method") -> tuple[Episodes, bool]:
    """Read and validate a demo file (or ``minari:DATASET_ID``, a local Minari dataset) for
    ``env``; returns (episodes, has_actions)."""
    if path.startswith(MINARI):
        data = _read_minari(path[len(MINARI):], env)
    else:
        if os.path.isdir(path):
            raise DemoFileError(f"demo file {path!r} is a folder; give the .npz file (gcil-jax demos writes one)")
        if not os.path.exists(path):
            raise DemoFileError(f"demo file {path!r} does not exist")
        data = _read_npz(path)
    for k in ("states", "goals", "lengths", "env"):
        if k not in data:
            raise DemoFileError(f"demo file {path!r} lacks key {k!r} (has: {', '.join(sorted(data)) or 'nothing'})")
    name = str(data["env"])
    if name != env.name:
        raise DemoFileError(f"demo file {path!r} is for env {name!r}, not {env.name!r}")
    if "version" in data and (np.ndim(data["version"]) != 0 or not np.issubdtype(np.asarray(data["version"]).dtype,
                                                                                  np.integer)):
        raise DemoFileError(f"demo key 'version' must be one integer, got {np.asarray(data['version']).tolist()!r}")
    if "version" in data and int(data["version"]) != env.version:
        raise DemoFileError(f"demo file {path!r} is for {env.name} version {int(data['version'])}, "
                            f"this is version {env.version}{getattr(env, 'VERSION_NOTE', '')}")
    T = env.horizon
    states, goals, lengths = data["states"], data["goals"], data["lengths"]
    if states.ndim != 3 or states.shape[1:] != (T + 1, env.obs_dim):
        raise DemoFileError(f"demo key 'states' has shape {states.shape}, expected (n, {T + 1}, {env.obs_dim})")
    n = states.shape[0]
    if n < 1:
        raise DemoFileError("demo file holds no demonstrations")
    if goals.shape != (n, env.goal_dim):
        raise DemoFileError(f"demo key 'goals' has shape {goals.shape}, expected ({n}, {env.goal_dim})")
    if lengths.shape != (n,) or not np.issubdtype(lengths.dtype, np.integer):
        raise DemoFileError(f"demo key 'lengths' must be {n} integers, got shape {lengths.shape} dtype {lengths.dtype}")
    if (lengths < 1).any() or (lengths > T).any():
        raise DemoFileError(f"demo key 'lengths' must lie in [1, {T}], got [{lengths.min()}, {lengths.max()}]")
    arrays = {"states": states, "goals": goals}
    has_actions = "actions" in data
    if has_actions:
        actions = data["actions"]
        if actions.shape != (n, T, env.act_dim):
            raise DemoFileError(f"demo key 'actions' has shape {actions.shape}, expected ({n}, {T}, {env.act_dim})")
        arrays["actions"] = actions
    elif require_actions:
        raise DemoFileError(f"demo file {path!r} has no 'actions' (state-only), but {what} needs expert actions; "
                            "state-only demos train goalgail/gail with --disc-input sg or ssg and --no-expert-replay")
    else:
        actions = np.zeros((n, T, env.act_dim), np.float32)
    bounds = env.bounds()
    limits = {"states": bounds["obs"], "goals": bounds["goal"],
              "actions": (-np.ones(env.act_dim, np.float32), np.ones(env.act_dim, np.float32))}
    if not require_actions:  # never read by this run: not checked, and zeros in their place
        arrays.pop("actions", None)
        actions = np.zeros((n, T, env.act_dim), np.float32)
    for k, v in arrays.items():
        if not np.issubdtype(v.dtype, np.floating):
            raise DemoFileError(f"demo key {k!r} must be floating point, got {v.dtype}")
        _check_within(k, v, None if k == "goals" else lengths + (1 if k == "states" else 0), limits[k], env.name)
    states = states.astype(np.float32)
    eps = Episodes(obs=jnp.asarray(states), ag=env.achieved_goal(jnp.asarray(states)),
                   actions=jnp.asarray(actions, jnp.float32), goal=jnp.asarray(goals, jnp.float32),
                   length=jnp.asarray(lengths, jnp.int32))
    return eps, has_actions


def write_arrays(path: str, data: dict[str, np.ndarray]) -> None:
    """A demo file from arrays as :func:`load` reads them (whole or not at all)."""
    tmp = f"{path}.tmp"
    with open(tmp, "wb") as f:  # np.savez would append .npz to a name without it
        np.savez(f, **data)
    os.replace(tmp, path)


def read_arrays(source: str, env: GoalEnv) -> dict[str, np.ndarray]:
    """The raw arrays of a demo file or a ``minari:`` dataset (unvalidated: :func:`load` checks)."""
    return _read_minari(source[len(MINARI):], env) if source.startswith(MINARI) else _read_npz(source)


def _read_npz(path: str) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` archive, read without unpickling; one-line errors."""
    import zipfile

    with open(path, "rb") as f:
        head = f.read(6)
    if head.startswith(b"\x93NUMPY"):
        raise DemoFileError(f"demo file {path!r} holds one bare array (.npy), not the .npz archive of named "
                            "arrays that gcil-jax demos writes")
    if not head.startswith(b"PK"):
        raise DemoFileError(f"demo file {path!r} is not an .npz archive (it does not start with the zip signature)")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, EOFError, OSError) as e:
        raise DemoFileError(f"demo file {path!r} is not a readable .npz archive ({type(e).__name__})") from None
    except ValueError as e:
        what = ("holds Python objects, which are never unpickled" if "allow_pickle" in str(e)
                else f"cannot be read ({' '.join(str(e).split())})")
        raise DemoFileError(f"demo file {path!r} is not a valid demo archive: it {what}") from None
    except Exception as e:  # noqa: BLE001  (numpy's many ways to reject a damaged member)
        raise DemoFileError(f"demo file {path!r} is damaged ({type(e).__name__})") from None


def _check_within(key: str, v: np.ndarray, upto: np.ndarray | None, limits, task: str) -> None:
    """Finite values within the task's bounds, up to each episode's length (padding unchecked)."""
    lo, hi = limits
    valid = np.ones(v.shape[:1], bool) if upto is None else np.arange(v.shape[1])[None, :] < upto[:, None]
    x = v[valid]  # (m, dim): the valid rows, in order
    bad = ~np.isfinite(x)
    if bad.any():
        i, d = np.argwhere(bad)[0]
        raise DemoFileError(f"demo key {key!r} contains NaN or inf ({_at(np.argwhere(valid)[i], d)})")
    out = (x < lo - 1e-4 * (1 + np.abs(lo))) | (x > hi + 1e-4 * (1 + np.abs(hi)))  # a bound may be infinite
    if out.any():
        i, d = np.argwhere(out)[0]
        raise DemoFileError(f"demo key {key!r} has {x[i, d]:.6g} at {_at(np.argwhere(valid)[i], d)}, outside "
                            f"{task}'s bounds [{lo[d]:.6g}, {hi[d]:.6g}] for that dimension")


def _at(idx, dim) -> str:
    return f"episode {idx[0]}" + (f", step {idx[1]}" if len(idx) > 1 else "") + f", dimension {dim}"
