"""The plan as move_base hands it to the local planner (`vagn.planners.plan`, where these pure
geometry functions live so that the planners and the move_base loop need not import ingest)."""

from vagn.planners.plan import PRUNE_DISTANCE_SQ, clip_windows, local_goals, pruned_starts

__all__ = ["PRUNE_DISTANCE_SQ", "clip_windows", "local_goals", "pruned_starts"]
