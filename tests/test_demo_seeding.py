"""Built-in demos drawn per training seed (the default) or shared: which demos each seed of a
vmapped run learns from, against separately drawn sets."""
import dataclasses

import numpy as np

from gcil_jax import demos as dm
from gcil_jax.config import Config
from gcil_jax.runs import build, load_demos, seed_ids

CFG = Config(env="four_rooms", seeds=3, seed=2, hidden=(16, 16), disc_hidden=(16, 16), n_demos=4, total_steps=1000,
             demo_seed=5)


def _expert_obs(cfg):
    env, _, fns = build(cfg)
    return env, load_demos(cfg, env), np.asarray(fns.init(seed_ids(cfg)).expert.obs)


def test_each_seed_learns_from_demos_seeded_by_demo_seed_plus_its_seed():
    env, first, got = _expert_obs(CFG)
    for i, s in enumerate(range(CFG.seed, CFG.seed + CFG.seeds)):  # the oracle: demos drawn on their own
        own = dm.generate(env, CFG.n_demos, seed=CFG.demo_seed + s)
        np.testing.assert_allclose(got[i], np.asarray(own.obs), atol=1e-6)
    np.testing.assert_allclose(got[0], np.asarray(first.obs), atol=1e-6)  # load_demos() gives the first seed's
    assert not np.allclose(got[0], got[1])


def test_shared_demos_are_one_set_for_every_seed():
    env, _, got = _expert_obs(dataclasses.replace(CFG, demo_seeding="shared"))
    own = np.asarray(dm.generate(env, CFG.n_demos, seed=CFG.demo_seed).obs)
    for i in range(CFG.seeds):
        np.testing.assert_allclose(got[i], own, atol=1e-6)
