"""The built-in simulator: courses, sensors, the demonstrator, and writing real bags."""
