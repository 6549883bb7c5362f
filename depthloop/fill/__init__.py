"""Hole fills: Algorithm 1, the classical baselines and the networks run at native resolution."""
