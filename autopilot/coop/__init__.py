"""Cooperative path following: the coordination law, its estimators and graph
(:mod:`.coordination`) and the broadcast triggers of event-triggered communication
(:mod:`.triggers`), paper section 3.  Pure: time is passed in, no IO, no clock.
"""

from autopilot.coop.coordination import (
    CommGraph, Coordinator, CoordinationParams, NeighbourEstimator, OwnEstimator,
    coordination_correction_per_s, disagreement, normalised_progress, paper_fig6_graph,
    speed_reference_bounds_m_s, speed_reference_m_s,
)
from autopilot.coop.triggers import (
    ContinuousTrigger, PeriodicTrigger, StateTrigger, TimeTrigger, Trigger, TriggerState,
    trigger_for_mode,
)

__all__ = [
    "CommGraph", "Coordinator", "CoordinationParams", "NeighbourEstimator", "OwnEstimator",
    "coordination_correction_per_s", "disagreement", "normalised_progress", "paper_fig6_graph",
    "speed_reference_bounds_m_s", "speed_reference_m_s",
    "ContinuousTrigger", "PeriodicTrigger", "StateTrigger", "TimeTrigger", "Trigger",
    "TriggerState", "trigger_for_mode",
]
