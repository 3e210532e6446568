"""The simulated workstation: rigid-body physics, tyres, actuators and sensors."""
