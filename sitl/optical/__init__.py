"""Underwater optical channel of the SITL world (truth side).

``link_budget``: pure functions from geometry to received power, SNR, BER and frame error
rate (Lambertian LED, Beer-Lambert water, PIN receiver with shot and thermal noise, OOK),
calibrated so the link just closes at boresight at 2 m; also the data of the paper's Fig. 5
(``python -m sitl.optical.link_budget --fig5``).
``medium``: ``OpticalMedium``, the line-of-sight water between the modem heads: per-head
transmit queues, airtime, frame losses drawn from the link budget at the current geometry,
and the optical power each photodiode sees.
``spec``: ``OpticalSpec``, the scenario's ``[optical]`` table, which builds the three above.
``network``: ``OpticalNetwork``, the world's medium and per-vehicle modems
(``sitl.devices.optical_modem``), stepped with the heads' true geometry, and optical.csv.

Nothing is imported here, so that ``python -m sitl.optical.link_budget`` runs the module once.
"""
