"""Reproductions of the paper's figures (one module per figure)."""
