"""Datasets: the synthetic stereo street-scene renderer and the torch datasets read from disk."""
