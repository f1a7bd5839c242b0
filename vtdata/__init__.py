"""vtdata: visuo-tactile LeRobot datasets from the simulated Franka + Allegro, and the command line."""

__version__ = "0.1.0"
