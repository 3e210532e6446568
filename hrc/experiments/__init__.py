"""Experiments on the moving floor: each sets up a world, runs the robot, measures."""
