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
