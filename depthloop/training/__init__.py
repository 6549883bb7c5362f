"""The training loop, fitting a U-Net on a prepared tree, and data-parallel helpers."""
