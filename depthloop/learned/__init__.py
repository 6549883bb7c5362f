"""The learned guided family: opt in (experiments/guided/dvc.yaml); the default path never
imports it. Its fillers beat what they are built from on some scored set, and lose to the
default fill on the real frames (docs/results.md).
"""
