"""Studies over the core: the offline closed loop, Table II, test instances, the benchmark."""
