"""Plots, animations and progress bars."""
