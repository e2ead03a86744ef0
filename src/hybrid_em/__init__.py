"""hybrid-em: predictive energy management for hybrid-electric aircraft (ROS-free core).

Units: the core follows the paper and works per propulsion system in MW, MJ and kg/s, with the
whole aircraft's mass in kg; every name carries its unit. ROS adapters convert to SI.
"""

__version__ = "0.1.0"
