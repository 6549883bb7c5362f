"""Metrics (Eq. 3, Eq. 4, hole and depth errors), timing and the Markdown report."""
