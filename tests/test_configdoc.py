"""The committed configuration reference is the one the code generates (docs match code)."""
from pathlib import Path

from gcil_jax import configdoc


def test_configuration_reference_is_current():
    committed = (Path(__file__).parents[1] / "docs" / "configuration.md").read_text()
    assert committed == configdoc.markdown(), "regenerate: python -m gcil_jax.configdoc > docs/configuration.md"
