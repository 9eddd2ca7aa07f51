"""Trajectories: anything with ``sample(t) -> FlatSample`` and a ``duration``."""
