# Guidance waypoints of the reference mission (paper, Fig. 4; the same points in the authors' code).
# Both profiles are interpolated with shape-preserving piecewise cubics (PCHIP) and sampled every
# delta; see hybrid_em.profile. Loaded by params.load_scenario when a parameter set has no
# flight_plan key of its own.
flight_plan:
  plan_id: reference            # which plan; amendments keep it (its revision: their count)
  duration_s: 3600.0            # flight time T (Table I)
  # (time s, true airspeed m/s): 131.9263 m/s at take-off and landing, 190 m/s cruise (Sec. VI-A)
  speed_waypoints:
    - [0.0, 131.9263]
    - [500.0, 190.0]
    - [2000.0, 190.0]
    - [3600.0, 131.9263]
  # (time s, altitude m): climb to the 12750 m cruise altitude by t = 1000 s, descent from 2000 s
  altitude_waypoints:
    - [0.0, 0.0]
    - [1000.0, 12750.0]
    - [2000.0, 12750.0]
    - [3600.0, 0.0]
