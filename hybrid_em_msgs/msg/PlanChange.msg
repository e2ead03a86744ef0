# One accepted amendment of a flight plan (hybrid_em.params.PlanChange), in the order applied.

uint8 HOLD=0             # level flight at the altitude and airspeed of start_time for value s
uint8 CRUISE_ALTITUDE=1  # to the cruise altitude value (m) at the mean vertical rate (m/s)
uint8 CRUISE_AIRSPEED=2  # to the cruise airspeed value (m/s) at the mean acceleration (m/s^2)
uint8 CUT=3              # value s of cruise removed from start_time (a shortcut)

uint8 kind               # one of the constants above (1)
float64 start_time       # mission time the change starts at, on the plan it amends (s)
float64 value            # hold, cut: duration (s); cruise altitude (m); cruise airspeed (m/s)
float64 rate             # cruise altitude: vertical rate (m/s); airspeed: acceleration (m/s^2); else 0
