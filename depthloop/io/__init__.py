"""Formats and files: the Cityscapes layout and encoding, atomic outputs, image panels."""
