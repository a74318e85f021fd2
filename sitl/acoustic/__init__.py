"""Underwater acoustic channel of the SITL world (truth side).

``link_budget``: pure functions from range to SNR and frame error rate (Thorp absorption,
spreading, Urick/Coates ambient noise, BFSK or ns-3 PER-step errors).
``medium``: ``AcousticMedium``, the shared water: broadcast with propagation delay, half
duplex, collisions, random losses and outages, decided per reception.
The per-vehicle modem firmware (queue and MAC) is ``sitl.devices.acoustic_modem``.
"""

from sitl.acoustic.link_budget import ErrorModel, LinkBudgetParams
from sitl.acoustic.medium import AcousticMedium, AcousticParams, Delivery, NodeStats

__all__ = ["AcousticMedium", "AcousticParams", "Delivery", "ErrorModel",
           "LinkBudgetParams", "NodeStats"]
