"""Stereo facts below every user of them: the matcher and the geometry of a map's holes.

- ``matcher``: ``measure_disparity`` (OpenCV StereoSGBM and the texture test), the measurement
  of the synthetic renderer, of the real frames, and the band re-match of the default fill;
- ``holes``: where a map's holes lie and what they are (``left_band``), and whether a tree has
  the right views a stereo fill reads (``has_right_views``).
"""
