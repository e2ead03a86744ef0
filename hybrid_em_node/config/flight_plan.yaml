# ROS parameters of the flight_plan node (hybrid_em_node): --ros-args --params-file this file.
# The waypoints themselves are in flight_plan.yaml (the core's format, also read by
# hybrid_em.params); flight_plan_file defaults to that file.
flight_plan:
  ros__parameters:
    sample_interval: 60.0       # delta of the published profile (s); keep it the plant's
    horizon_grid: paper         # 'paper': ceil(T/delta) samples; 'code': T/delta + 1
