"""hybrid_em_node: ROS 2 adapters over the hybrid_em core (flight plan, energy manager, recorder).

Modules: :mod:`.flight_plan`, :mod:`.energy_manager`, :mod:`.recorder` (one node each). What
they share with plant_sim (QoS, conversions, parameter tables, main()) is in ``hybrid_em_ros``.
"""
