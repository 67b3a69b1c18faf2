"""The planner's config (torch-free, so that ``madrep --help`` stays fast)."""
from __future__ import annotations

from dataclasses import dataclass

from madrep.config import option


@dataclass
class PlanDistConfig:
    """Plan-Dist (Algorithm 8.1). For sampled sequences a_{0:H-1} ~ U(A^H), n = 1..N:

        z_0 = phi_theta(s),  z_{t+1} = rho_zeta(z_t, a_t),  r(a_{0:H-1}) = -sum_{t=0}^{H} d(z_t, z_goal)
        act a*_0 of argmax_n r,  replan at every step.
    """

    n_sequences: int = option(1024, "N, sampled action sequences per step.", minimum=1)
    horizon: int = option(10, "H, length of each sequence.", minimum=1)
    bins: int = option(5, "Box actions: K bins per dimension.", minimum=2)
