# Planned flight profile (speed and altitude versus time), sampled at a fixed interval.
# All arrays have the same length, one element per sample.

std_msgs/Header header
float64 sample_interval             # time between samples (s)
float64[] time                      # mission time of each sample (s)
float64[] airspeed                  # true airspeed (m/s)
float64[] flight_path_angle         # flight path angle (rad)
float64[] altitude                  # altitude (m)
float64[] airspeed_rate             # airspeed time derivative (m/s^2)
float64[] flight_path_angle_rate    # flight path angle time derivative (rad/s)
float64[] climb_rate                # altitude time derivative (m/s)
# The plan's definition, from which a node rebuilds the identical hybrid_em FlightPlan: the
# waypoints as filed (time, value pairs) and the amendments accepted since, in order.
string plan_id                      # which flight plan (amendments keep it)
uint32 revision                     # 0 as filed, one more per accepted amendment (1)
float64 duration                    # flight time of this revision, holds and cuts included (s)
float64[] speed_waypoint_time       # filed airspeed waypoints: mission time (s)
float64[] speed_waypoint_value      # filed airspeed waypoints: true airspeed (m/s)
float64[] altitude_waypoint_time    # filed altitude waypoints: mission time (s)
float64[] altitude_waypoint_value   # filed altitude waypoints: altitude (m)
PlanChange[] changes                # accepted amendments, in the order applied (1)
