"""Sensors: the motion-capture system."""
