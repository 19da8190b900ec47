"""Sweeps, scenes, figures: the exploration front end."""
