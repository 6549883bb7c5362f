"""What each DVC stage does, as functions of paths and plain values (``stages/`` calls them)."""
