"""Planning: costmaps, global planners, local planners and goals that move with a car."""
