"""hrc: the framework around the robot software.

A simulated moving-floor workstation (pymunk), sensor simulators, experiments, studies and
reports. It drives ``navstack`` (the robot's software) exactly as a real robot would: sensor
messages and time in, wheel commands out.
"""
