"""Tuning: CMA-ES per context so that the replayed planner reproduces the demonstration."""
