"""Simulated ArduCopter-like vehicle speaking MAVLink 2 over UDP."""
