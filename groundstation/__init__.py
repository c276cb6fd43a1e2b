"""Ground station: plans the secure relay mission, estimates, controls and records it."""
