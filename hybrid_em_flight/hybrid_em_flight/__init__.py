"""hybrid_em_flight: the flight launcher (``make flight``, ``ros2 run hybrid_em_flight flight``).

ROS-free, tested without DDS: :mod:`.flight_setup` (options, command lines, the endpoints to
wait for), :mod:`.readiness` (waiting rules, the lifecycle steps), :mod:`.processes` (start,
wait, stop), :mod:`.faults` (the fault plan and the kill supervisor), :mod:`.summary` (the
printed summary and timeline) and :mod:`.bag_repair`. On ROS: :mod:`.graph_readiness` (the
launcher's graph probe node), :mod:`.fault_injection` (its relays), :mod:`.launcher` (one
flight's processes) and :mod:`.flight` (the command line). Importing the package imports no
rclpy.
"""
