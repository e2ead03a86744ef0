"""hybrid_em_ros: what the hybrid-em nodes share (hybrid_em_node's three and plant_sim).

Modules: :mod:`.interfaces` (QoS profiles; the names are the core's :mod:`hybrid_em.names`),
:mod:`.conversions` (message <-> core), :mod:`.parameters` (``ParamSpec`` tables),
:mod:`.node_main` (the nodes' ``main()``), :mod:`.recording` (crash-safe rosbag2 bags, their
repair). Importing the package imports no rclpy.
"""
