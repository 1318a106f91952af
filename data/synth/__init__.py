"""Synthetic RGB-D staircases with exact ground truth (numpy + OpenCV only)."""
