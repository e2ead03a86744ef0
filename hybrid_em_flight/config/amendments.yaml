# Flight-plan amendments in flight (hybrid_em.amendments), one per item, each taken at the first
# step boundary at or after its at_s (mission time, s):
#   hybrid-em simulate --amend hybrid_em_flight/config/amendments.yaml
#   make flight FLIGHT_ARGS='--amend hybrid_em_flight/config/amendments.yaml'
- {at_s: 900, cruise_airspeed_m_s: 170}   # from 190 m/s, at 0.25 m/s^2 (acceleration_m_s2)
- {at_s: 1200, hold_s: 600}               # level at the altitude and airspeed of 1200 s
- {at_s: 1900, cruise_altitude_m: 11000}  # from 12750 m, at 10 m/s (vertical_rate_m_s)
- {at_s: 2100, cut_s: 300}                # 300 s of cruise removed (a shortcut)
- {at_s: 2160, cut_s: 6000}               # refused: longer than the cruise left
