"""Dataset collection: random walks, and DDQN / DDPG trajectories recorded while they learn."""
from madrep.collect.core import POLICIES, CollectResult, collect, format_collect_summary
from madrep.envs.grid_walks import grid_random_walks

__all__ = ["POLICIES", "CollectResult", "collect", "format_collect_summary", "grid_random_walks"]
