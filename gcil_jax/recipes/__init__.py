"""Recipes: per task, named sets of config fields that produced a reported result.

``gcil_jax/recipes/TASK.toml`` holds ``version``, ``default`` (the recipe ``gcil-jax train``
uses), ``experiments`` (the one ``gcil-jax experiment`` uses) and one table per recipe: its
``description``, an optional ``base`` recipe it starts from, config fields, and
``[RECIPE.ALGO]`` tables with fields for one method.  A config resolves in layers::

    base defaults  <  recipe (its base first)  <  recipe's [ALGO] table  <  --config file  <  flags
"""
from __future__ import annotations

import dataclasses
import functools
import tomllib
from importlib import resources
from typing import Any

from gcil_jax.config import FIELDS, SECTIONS, TASKS, Config, coerce, field_kind
from gcil_jax.methods import ALGOS

META_KEYS = ("description", "base")


@functools.cache
def recipe_file(env: str) -> dict[str, Any]:
    """The parsed recipe file of task ``env``."""
    try:
        text = resources.files(__name__).joinpath(f"{env}.toml").read_text()
    except FileNotFoundError:
        raise ValueError(f"task {env!r} has no recipe file") from None
    return tomllib.loads(text)


def names(env: str) -> list[str]:
    return [k for k, v in recipe_file(env).items() if isinstance(v, dict)]


def default_name(env: str, purpose: str = "train") -> str:
    """The recipe ``gcil-jax train`` (``purpose="train"``) or ``experiment`` uses on ``env``."""
    f = recipe_file(env)
    return f["default"] if purpose == "train" else f.get("experiments", f["default"])


def fields_of(env: str, name: str, algo: str | None) -> dict[str, Any]:
    """The fields recipe ``name`` of task ``env`` sets for method ``algo`` (its base first)."""
    f = recipe_file(env)
    if name not in names(env):
        raise ValueError(f"unknown recipe {name!r} for {env}; choose from {', '.join(names(env))}")
    table = f[name]
    out = fields_of(env, table["base"], algo) if "base" in table else {}
    for k, v in table.items():
        if k in META_KEYS or isinstance(v, dict):
            continue
        out[k] = v
    if algo is not None and isinstance(table.get(algo), dict):
        out.update(table[algo])
    bad = [k for k in out if k not in FIELDS]
    if bad:
        raise ValueError(f"recipe {env}:{name} sets unknown fields: {', '.join(bad)}")
    return out


def description(env: str, name: str) -> str:
    return recipe_file(env)[name].get("description", "")


def flatten(d: dict[str, Any], where: str) -> dict[str, Any]:
    """A config dict with optional section tables (``[task]``, ``[learner]``, ...) as flat fields."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            if k not in SECTIONS:
                raise ValueError(f"{where}: unknown section [{k}]; sections are {', '.join(SECTIONS)}")
            for kk, vv in v.items():
                if kk in out:
                    raise ValueError(f"{where}: {kk} is set twice")
                out[kk] = vv
        else:
            if k in out:
                raise ValueError(f"{where}: {k} is set twice")
            out[k] = v
    unknown = [k for k in out if k not in FIELDS]
    if unknown:
        raise ValueError(f"{where}: unknown config keys: {', '.join(sorted(unknown))}")
    return out


def load_config_file(path: str) -> dict[str, Any]:
    """A full or partial config from a TOML file (flat, or by section as ``--print-config`` writes it)."""
    try:
        with open(path, "rb") as fh:
            d = tomllib.load(fh)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"--config {path!r} is not valid TOML: {e}") from None
    return flatten(d, f"--config {path!r}")


def resolve(env: str | None = None, recipe: str | None = None, layers: tuple[dict[str, Any], ...] = (),
            purpose: str = "train") -> Config:
    """The config of task ``env`` (or the one the layers name) with ``recipe`` (or the task's
    default for ``purpose``), then each dict of ``layers`` (a config file, flags) on top.  A
    given ``recipe`` wins over one a layer names."""
    merged: dict[str, Any] = {}
    for layer in layers:
        merged.update(layer)
    env = merged.get("env") or env or Config().env
    if not isinstance(env, str) or env not in TASKS:
        raise ValueError(f"unknown env {env!r}; choose from {', '.join(sorted(TASKS))}")
    algo = merged.get("algo")
    recipe = recipe or merged.get("recipe") or default_name(env, purpose)
    from_recipe = fields_of(env, recipe, None)
    algo = algo or from_recipe.get("algo") or Config().algo
    if not isinstance(algo, str) or algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}; choose from {', '.join(ALGOS)}")
    d = {"env": env, **fields_of(env, recipe, algo), "recipe": recipe, "recipe_version": recipe_file(env)["version"]}
    for layer in layers:
        d.update({k: v for k, v in layer.items() if k not in ("recipe", "recipe_version")})
    d.update(env=env, algo=algo)
    cfg = dataclasses.replace(Config(), **{k: coerce(k, v) for k, v in d.items()})
    return cfg.validate()


def to_toml(cfg: Config) -> str:
    """``cfg`` as TOML, one table per section (None written as the field's token)."""
    import tomli_w

    tables: dict[str, dict[str, Any]] = {s: {} for s in SECTIONS}
    for name, f in FIELDS.items():
        v = getattr(cfg, name)
        if v is None:
            v = f.metadata["none"]
        elif field_kind(f) == "sizes":
            v = list(v)
        tables[f.metadata["section"]][name] = v
    head = (f"# gcil-jax config: {cfg.env}, {cfg.algo}, recipe {cfg.recipe} (version {cfg.recipe_version}); "
            "load with --config FILE\n")
    return head + tomli_w.dumps(tables)
