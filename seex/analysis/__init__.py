"""Analyses of trained agents (separation of the learned mask; later uncertainty, OOD, ...)."""
