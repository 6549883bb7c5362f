"""Benchmarks and measurements run from the repository root, each alone or all at once
(``python -m tools.speed``: ``tools.network_speed``, ``tools.native``, ``tools.png_levels``;
``tools.tradeoff``, ``tools.scale``, ``tools.pipeline_times``: ``dvc repro`` stage by stage);
they import ``depthloop`` like a user and ship outside its wheel. ``tools.bench_common`` and
``tools.bench_networks`` hold what the benchmarks share."""
