"""Perception of what the map does not hold: people in the laser returns."""
