"""Plots shared by the CLI reports and the notebooks: each takes an ``ax`` and returns it."""
