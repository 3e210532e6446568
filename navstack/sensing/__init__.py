"""Sensing the assembly line: belt speed, belt edges and surface motion from the robot's sensors."""
