"""Benchmarks and measurements run from the repository root (``python -m tools.speed``,
``python -m tools.scale``); they import ``depthloop`` like a user and ship outside its wheel."""
