"""Figures: plot_*(data, ax=None) -> Figure. Draws, never computes."""
