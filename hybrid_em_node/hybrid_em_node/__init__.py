"""hybrid_em_node: ROS 2 adapters over the hybrid_em core (flight plan, energy manager, recorder).

Modules: :mod:`.interfaces` (topic/service names, QoS), :mod:`.conversions` (message <-> core),
:mod:`.flight_plan`, :mod:`.energy_manager`, :mod:`.recorder` (nodes) and :mod:`.flight`
(separate-process closed-loop flight and its summary).
"""
