"""Viewers beyond the matplotlib window: :mod:`lidarmap.viz.rerun` (extra ``viewer``)."""
