"""Cooperative path following: the coordination law, its estimators and graph
(:mod:`.coordination`) and the broadcast triggers of event-triggered communication
(:mod:`.triggers`), paper section 3.  Pure: time is passed in, no IO, no clock.
"""

from autopilot.coop.coordination import (
    PAPER_K_GAMMA,
    CommGraph,
    CoordinationParams,
    Coordinator,
    NeighbourEstimator,
    OwnEstimator,
    coordination_correction_per_s,
    disagreement,
    k_gamma_from_arc_length,
    normalised_progress,
    paper_fig6_graph,
    speed_reference_bounds_m_s,
    speed_reference_m_s,
)
from autopilot.coop.triggers import (
    ContinuousTrigger,
    PeriodicTrigger,
    StateTrigger,
    StateTriggerParams,
    TimeTrigger,
    TimeTriggerParams,
    Trigger,
    TriggerState,
    trigger_for_mode,
)

__all__ = [
    "PAPER_K_GAMMA", "CommGraph", "Coordinator", "CoordinationParams", "NeighbourEstimator",
    "OwnEstimator", "coordination_correction_per_s", "disagreement", "k_gamma_from_arc_length",
    "normalised_progress", "paper_fig6_graph", "speed_reference_bounds_m_s", "speed_reference_m_s",
    "ContinuousTrigger", "PeriodicTrigger", "StateTrigger", "StateTriggerParams", "TimeTrigger",
    "TimeTriggerParams", "Trigger", "TriggerState", "trigger_for_mode",
]
