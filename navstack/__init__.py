"""navstack: the robot's software for moving floors.

It takes sensor messages and time and returns wheel commands. It knows nothing of the
simulator (``hrc``) or of the human models (``humans``): a ROS node could wrap it unchanged.
"""
