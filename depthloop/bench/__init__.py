"""Speed and scale benchmarks: ``python -m depthloop.bench.speed``, ``depthloop.bench.scale``."""
