"""The HRL agent of thesis ch. 6 (Algorithm 6.1): a manager over the task SMDP it discovers, DDQN-PER workers.

OGBench-style: ``HRLAgent.create(env, regions, config, seed)``, ``agent.learn(env, steps, on_episode)``
(act, store, update inside), ``agent.act(obs, state)`` for the greedy hierarchical policy.

Each env step: the running option o picks an action (the exploration option o_z^e acts uniformly
at random; o_{z,z'} ε-greedily with its worker), the transition is stored for every option of z
(hindsight relabelled) and every worker of z takes a DDQN-PER step (``worker_updates="region"``;
"active": only o's). An option ends when the region changes, after ``option_steps`` steps, or with
the episode. Its return R (the sum of env rewards while it ran) is one sample of eq. 6.3 for the
option o_{z,z'} of the region transition z -> z' it actually made (the deterministic model of
§6.2.2 credits a transition's reward to that transition only: an o_{z,z'} that stumbled onto the
goal must not look like a rewarding way into z'), and of o_z^e when o was the exploration option
(its value has no continuation). A new region adds its exploration option; a new region transition z -> z' adds
o_{z,z'} and its worker; a terminal state is a region of its own (§6.2.2). After every option the
manager re-plans by value iteration and picks the next option ε-greedily (ties broken at random, or, with
``manager_ties="visits"``, toward the option whose target region the agent has spent fewest steps in); its ε
decays once per iteration of Algorithm 6.1, i.e. per env step (``manager_eps_per="step"``, the default), like
the workers' ε of Table 6.1 (before the first reward every option value is 0, so the greedy choice is the
tie-break: uniform over the region's options with random ties, the thesis' random walk over options; toward the
least-visited region with "visits", the default, which found NineRooms3's goal where the random walk did not).
"""
from __future__ import annotations

from typing import Any, Callable, Hashable

import numpy as np

from madrep.agents.common import Boundary, greedy_fewest_ties, option_policy, run_episode
from madrep.agents.q_worker import EpsilonGreedy

from .smdp import EXPLORE, TaskSMDP
from .workers import OptionWorkers

RegionOf = Callable[[np.ndarray, np.ndarray], Hashable]  # (obs, integer state) -> region key


def target_visits(options: np.ndarray, src: list[int], dst: list[int], visits: np.ndarray) -> np.ndarray:
    """Env steps spent so far in each option's target region (an exploration option's: its own region), the counts
    of --manager-ties visits (count-based tie-breaking, not in the thesis; ``common.greedy_fewest_ties``)."""
    d = np.asarray(dst)[options]
    target = np.where(d == EXPLORE, np.asarray(src)[options], d)
    return np.concatenate([visits, np.zeros(max(0, int(target.max()) + 1 - len(visits)), visits.dtype)])[target]


def region_key(regions: RegionOf, obs: np.ndarray, state: np.ndarray, terminated: bool) -> tuple[Hashable, bool]:
    """g(s), or the terminal state itself as a region of its own (§6.2.2)."""
    if terminated:
        return ("terminal",) + tuple(int(v) for v in state), True
    return regions(obs, state), False


class HRLAgent:
    """Manager (task SMDP + value iteration) and workers (one DDQN-PER per option)."""

    def __init__(self, smdp: TaskSMDP, workers: OptionWorkers, regions: RegionOf, cfg: Any, seed: int) -> None:
        self.smdp, self.workers, self.regions, self.cfg = smdp, workers, regions, cfg
        self.rng = np.random.default_rng([seed, 3])
        self.manager_eps = EpsilonGreedy(cfg.manager_eps_decay, cfg.manager_eps_min)
        self.q = np.zeros(0)
        self.visits = np.zeros(0, np.int64)  # env steps spent in each region (manager_ties="visits")
        self.explore_only = False

    @classmethod
    def create(cls, env: Any, regions: RegionOf, cfg: Any, seed: int) -> "HRLAgent":
        return cls(TaskSMDP(), OptionWorkers(env.observation_space, env.action_space.n, cfg, seed), regions, cfg, seed)

    def new_task(self, regions: RegionOf | None = None) -> None:
        """HRL-TRANSFER: keep the SMDP graph and the workers, reset the manager's values (§6.2.3)."""
        self.smdp.reset_values()
        self.manager_eps = EpsilonGreedy(self.cfg.manager_eps_decay, self.cfg.manager_eps_min)
        # the visit counts (manager_ties="visits") are of the world's regions, not of the task: they carry over. Reset,
        # a region an earlier task ended in (its goal, a terminal region) would stay unvisited and win every tie.
        self.q = self.smdp.plan(self.cfg.manager_gamma)
        if regions is not None:
            self.regions = regions

    # ------------------------------------------------------------------ manager
    def _region(self, key: Hashable, terminal: bool) -> int:
        return self.smdp.region(key, terminal)[0]

    def _link(self, z: int, z2: int) -> int:
        k, new = self.smdp.link(z, z2)
        if new:
            self.workers.add_option(k, z, z2)
        return k

    def choose(self, z: int, greedy: bool = False) -> int:
        """GETOPTION: ε-greedy over the options of region z on the value-iteration Q (random ties)."""
        opts = self.smdp.options_of[z]
        if greedy:
            eps = 0.0
        elif self.explore_only:
            eps = 1.0
        else:  # --manager-eps-per step: ε decays once per iteration of Alg. 6.1 (one env step), in learn(); option: here
            eps = self.manager_eps.step() if self.cfg.manager_eps_per == "option" else self.manager_eps.eps
        if self.rng.random() < eps:
            return int(opts[self.rng.integers(len(opts))])
        q = self.q[opts] if len(self.q) >= self.smdp.n_options else np.zeros(len(opts))
        if self.cfg.manager_ties == "visits" and not greedy:
            counts = lambda b: target_visits(np.asarray(opts)[b], self.smdp.src, self.smdp.dst, self.visits)  # noqa: E731
        else:
            counts = np.zeros_like  # ties at random
        return int(opts[greedy_fewest_ties(q, counts, self.rng)])

    def _visit(self, z: int) -> None:
        if z >= len(self.visits):
            self.visits = np.concatenate([self.visits, np.zeros(max(z + 1 - len(self.visits), 16), np.int64)])
        self.visits[z] += 1

    def _act(self, o: int, obs: np.ndarray, greedy: bool) -> int:
        if self.smdp.dst[o] == EXPLORE:
            return int(self.rng.integers(self.workers.n_actions))
        return self.workers.act(o, obs, greedy)

    # ------------------------------------------------------------------ learning
    def learn(self, env: Any, steps: int, on_episode: Callable[[int, float, int], None] | None = None, *, seed: int = 0,
              start: int = 0, boundary: Boundary | None = None) -> None:
        """Algorithm 6.1 for ``steps`` env steps; ``on_episode(step, return, length)`` after every episode."""
        cfg, smdp = self.cfg, self.smdp
        obs, info = env.reset(seed=seed if start == 0 else None)
        key, _ = region_key(self.regions, obs, info["state"], False)
        z = self._region(key, False)
        if start == 0:  # a boundary (start > 0) has the values of the option that ended the episode
            self.q = smdp.plan(cfg.manager_gamma)
        o, ret, t_opt, ep_ret, ep_len = None, 0.0, 0, 0.0, 0
        for step in range(start + 1, steps + 1):
            if o is None:
                o, ret, t_opt = self.choose(z), 0.0, 0
            a = self._act(o, obs, False)
            obs2, r, term, trunc, info = env.step(a)
            if cfg.manager_eps_per == "step":
                self.manager_eps.step()
            key2, is_term = region_key(self.regions, obs2, info["state"], term)
            z2 = self._region(key2, is_term)
            self._visit(z2)
            self.workers.store(z, obs, a, r, obs2, z2, term)
            ret += r
            t_opt += 1
            ep_ret += r
            ep_len += 1
            explore = smdp.dst[o] == EXPLORE
            if z2 != z:  # R is a sample of the option of the transition z -> z2 made (eq. 6.3), and of o_z^e if it ran
                k = self._link(z, z2)
                smdp.record(k, ret)
                if explore:
                    smdp.record(o, ret)
            elif explore and (t_opt >= cfg.option_steps or term or trunc):
                smdp.record(o, ret)
            if cfg.worker_updates == "region":  # every option of z holds this transition (relabelled): all learn from it
                self.workers.train_many(self.workers.options_in(z))
            else:
                self.workers.train(self._any_option(z) if explore else o)
            if z2 != z or t_opt >= cfg.option_steps or term or trunc:
                o = None
                self.q = smdp.plan(cfg.manager_gamma)
            obs, z = obs2, z2
            if term or trunc:
                if on_episode is not None:
                    on_episode(step, ep_ret, ep_len)
                if boundary is not None:
                    boundary(step)
                obs, info = env.reset()
                key, _ = region_key(self.regions, obs, info["state"], False)
                z = self._region(key, False)
                o, ep_ret, ep_len = None, 0.0, 0

    def _any_option(self, z: int) -> int:
        opts = self.workers.options_in(z)
        return int(opts[self.rng.integers(len(opts))]) if opts else -1

    # ------------------------------------------------------------------ greedy policy
    def greedy_episode(self, env: Any, seed: int | None = None) -> tuple[float, int]:
        """One episode of the greedy manager and greedy workers (random actions in a region without options): (return, length)."""
        def act(obs: np.ndarray, z: int | None, o: int | None) -> tuple[int, int | None]:
            if z is None or not self.smdp.options_of[z]:
                return int(self.rng.integers(self.workers.n_actions)), o
            o = self.choose(z, greedy=True) if o is None else o
            return self._act(o, obs, True), o

        place = lambda obs, info: self.smdp.index.get(region_key(self.regions, obs, info["state"], False)[0])  # noqa: E731
        return run_episode(env, option_policy(act, place, self.cfg.option_steps), seed)

    def option_graph(self) -> dict[str, Any]:
        return self.smdp.graph()
