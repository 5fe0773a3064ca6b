"""Reproductions of the paper's figures (``figures``), method comparisons (``compare``) and
diagnostic probes; installed as ``gcil_jax.experiments``."""

FIGURES = ("fig3", "fig4", "fig5", "fig2", "fig6", "disc_inputs")
from gcil_jax.config import TASKS as ENVS  # noqa: F401  (the tasks the figures run on)
