"""Obstacle-map fusion and target tracking with filterpy, and the zenoh message schemas."""
