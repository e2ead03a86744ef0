"""Solvers of the convex program (30) and the baselines: ADMM (Section V) and its compiled
kernel, the convex oracle, the nonconvex NLP, the heuristic plans, and the shared plan checks."""
