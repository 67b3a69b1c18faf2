"""Algorithms over learned representations: the Plan-Dist planner (Alg. 8.1), MAD centroid partitions
(Alg. 7.1, eq. 7.13) and centrality (eq. 7.15)."""
