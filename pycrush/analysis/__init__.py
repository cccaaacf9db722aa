"""Measurements of a run (pure numpy): one module per quantity, equation in the docstring."""
