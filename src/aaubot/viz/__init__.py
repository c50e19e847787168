"""Plots, video and logs."""
