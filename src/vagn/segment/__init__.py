"""Segmentation: the visual context of every step (by hand, as the paper, or automatically)."""
