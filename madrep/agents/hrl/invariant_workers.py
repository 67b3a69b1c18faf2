"""InvariantHRL workers (thesis §5.2.2, Algorithm 5.3): one SIL agent per option, eqs. 5.1 and 5.2.

Every option o_{z,z'} (reach region z') and o_z^{s,s'} (change the task state s -> s' in region z)
has its own actor-critic (Table 5.1: FC(64)-FC(64)) trained with loss 5.3,

    L(θ, ψ) = L(η̂_θ) + α H^π + L(V̂_ψ)

i.e. ``madrep.agents.sil.SILAgent``: one A2C step on the option's own trajectory (n-step returns,
n = ``sil_n_steps``) when the option ends (Alg. 5.3: UPDATEWORKER(B)), then M = ``inv_sil_updates`` SIL
steps (eq. 2.38) per n steps of the trajectory over its prioritized replay of successful trajectories. The per-step reward of the option MDP is the
count-based bonus β/√N(s') (§5.3.1) and, at the option's last step, eq. 5.1 (+ ρ of eq. 5.2 with
``--controllability``); the SIL replay stores the returns of eq. 5.1 (+ ρ) alone (``inv_sil_returns``
'option', not in the thesis: with the bonus in them the longest successes had the largest returns and
were imitated; 'bonus' keeps it). Hindsight relabelling: a trajectory that ended in (z', s) or (z, s') is a
success of o_{z,z'} / o_z^{s,s'} whichever option ran, and goes into that option's SIL replay.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from madrep.agents.sil import SILAgent, discounted_returns, make_actor_critic, n_step_returns

SUCCESS, WRONG, TIMEOUT, NEUTRAL, CUT = "success", "wrong", "timeout", "neutral", "cut"
TERMINAL_OUTCOMES = (SUCCESS, WRONG, TIMEOUT, NEUTRAL)  # the option MDP ends; CUT (episode truncated) bootstraps


def option_reward(outcome: str) -> float:
    """Eq. 5.1: r_{z,z'} = +1 when the option terminates in its target (region z' or task state s'),
    −0.1 when it terminates elsewhere (another neighbour region, another task state, the episode's
    end) or after its time limit of 100 steps (§5.1.3); 0 when the task state changed under a region
    option (NEUTRAL) or the episode was truncated (CUT)."""
    return {SUCCESS: 1.0, WRONG: -0.1, TIMEOUT: -0.1}.get(outcome, 0.0)


def controllability(successes: Sequence[bool], k: int = 10, lost: bool = False) -> float:
    """Eq. 5.2: ρ = G / K, the controllability bonus of a region option o_{z,z'} that succeeded.

    ``successes``: whether each option selected after o_{z,z'} terminated successfully, in order;
    only the first K (= ``k``, the thesis: 10) count and G is the number of successes among them.
    ``lost``: the episode ended in a failure (a lost life) before K options followed; the options that
    never ran count as failures, K = ``k`` fixed as in the thesis, so a success followed by a fall
    through two regions to its death gets 2/10, not 2/3. Otherwise (the time limit, the goal reached,
    or the ``inv_rho_end`` 'followed' variant) K is the number of options that actually followed;
    ρ = 0 when none did.
    """
    s = np.asarray(list(successes)[:k], dtype=bool)
    n = k if lost else len(s)
    return float(s.sum() / n) if n else 0.0


class Trajectory:
    """The buffer B of Algorithm 5.3: one option's (s, a, bonus) steps and its last next state."""

    __slots__ = ("obs", "actions", "bonus", "last_obs")

    def __init__(self) -> None:
        self.obs: list[np.ndarray] = []
        self.actions: list[int] = []
        self.bonus: list[float] = []
        self.last_obs: np.ndarray | None = None

    def add(self, obs: np.ndarray, action: int, bonus: float, next_obs: np.ndarray) -> None:
        self.obs.append(obs)
        self.actions.append(action)
        self.bonus.append(bonus)
        self.last_obs = next_obs

    def __len__(self) -> int:
        return len(self.actions)


class SILWorkers:
    """The SIL agent of every (non-exploration) option, keyed by option id."""

    def __init__(self, obs_space: Any, n_actions: int, cfg: Any, seed: int) -> None:
        self.obs_space, self.n_actions, self.cfg, self.seed = obs_space, int(n_actions), cfg, int(seed)
        self.agents: dict[int, SILAgent] = {}
        self.n_updates = 0

    def add(self, option: int) -> None:
        seed = self.seed * 100_003 + option
        self.agents[option] = SILAgent(make_actor_critic(self.obs_space, self.n_actions, self.cfg, seed), self.cfg, self.obs_space, seed)

    def drop(self, options: Sequence[int]) -> None:
        for o in options:
            self.agents.pop(o, None)

    def act(self, option: int, obs: np.ndarray, greedy: bool = False) -> int:
        return self.agents[option].act(obs, greedy)

    def _rewards(self, traj: Trajectory, outcome: str, rho: float, bonus: bool = True) -> np.ndarray:
        """Per-step rewards of the option MDP: β/√N(s') (``bonus``) plus eq. 5.1 (+ ρ, eq. 5.2) at the last step."""
        r = np.asarray(traj.bonus, dtype=np.float64) if bonus else np.zeros(len(traj))
        r[-1] += option_reward(outcome) + (rho if outcome == SUCCESS else 0.0)
        return r

    def _sil_rewards(self, traj: Trajectory, outcome: str, rho: float) -> np.ndarray:
        """The rewards whose returns go into the SIL replay: with the count bonus (``inv_sil_returns`` 'bonus', the
        A2C rewards) or eq. 5.1 (+ ρ) alone ('option': a successful trajectory is imitated for how soon it reached
        the target, not for how many novel cells it passed)."""
        return self._rewards(traj, outcome, rho, bonus=self.cfg.inv_sil_returns == "bonus")

    def finish(self, option: int, traj: Trajectory, outcome: str, rho: float = 0.0) -> None:
        """UPDATEWORKER(B): one A2C step on the trajectory, store it when it succeeded, M SIL steps."""
        agent, cfg = self.agents[option], self.cfg
        obs = np.stack(traj.obs)
        r = self._rewards(traj, outcome, rho)
        v_next = agent.values(np.concatenate([obs[1:], traj.last_obs[None]]))
        boot = 0.0 if outcome in TERMINAL_OUTCOMES else float(v_next[-1])
        actions = np.asarray(traj.actions, np.int64)
        rets = n_step_returns(r, v_next, cfg.gamma, cfg.sil_n_steps, boot)
        for i in range(0, len(rets), cfg.sil_n_steps):  # one A2C step per n steps (Table 5.1), as flat SIL
            agent.update(obs[i:i + cfg.sil_n_steps], actions[i:i + cfg.sil_n_steps], rets[i:i + cfg.sil_n_steps])
        if outcome == SUCCESS:
            self._store(agent, obs, actions, self._sil_rewards(traj, outcome, rho))
        m = cfg.inv_sil_updates * -(-len(traj) // cfg.sil_n_steps)  # M SIL steps per n env steps, as flat SIL
        for _ in range(m):
            agent.sil_update()
        self.n_updates += 1 + m

    def relabel(self, option: int, traj: Trajectory) -> None:
        """Hindsight: ``traj`` reached the target of ``option``; store it as that option's success."""
        obs = np.stack(traj.obs)
        self._store(self.agents[option], obs, np.asarray(traj.actions, np.int64), self._sil_rewards(traj, SUCCESS, 0.0))

    def _store(self, agent: SILAgent, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray) -> None:
        ret = discounted_returns(rewards, self.cfg.gamma)
        agent.buffer.add(obs, actions, ret, obs, np.zeros(len(ret), np.float32))
