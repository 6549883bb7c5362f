"""DVC stage entry points, one module per ``dvc.yaml`` stage; the work is in ``depthloop``."""
