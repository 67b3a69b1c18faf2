"""InvariantHRL (thesis ch. 5, Algorithms 5.1–5.3): an SMDP over a compression of the invariant state.

OGBench-style: ``InvariantHRL.create(env, config, seed)``, ``agent.learn(env, steps, on_episode)``
(act, discover, update inside), ``agent.act(obs)`` for the greedy hierarchical policy,
``agent.new_task()`` for transfer (Fig. 5.6).

Abstract state x = (z, s): z = f(x, y) = (⌊x/d⌋, ⌊y/d⌋) of the location (the invariant part, obs[0:2];
Fig. 5.2, d = ``--cell``; the thesis writes the sum ⌊x/d⌋ + ⌊y/d⌋, which merges diagonal cells, and
draws a grid), s = the task state, the rest of the observation (the inventory). Options:

    o_z^e         exploration option of region z: uniform random actions (§5.1.4)
    o_{z,z'}      region option: reach the neighbour z' from z, in any task state (§5.1.2)
    o_z^{s,s'}    task option: change the task state s -> s' inside z (§5.1.5)

An option runs until x changes, the episode ends or ``option_limit`` steps pass (Alg. 5.3).
Discovery (Alg. 5.1, 5.2): a new region z' adds o_{z'}^e; the first transition z -> z' adds o_{z,z'};
the first change s -> s' inside z adds o_z^{s,s'}. The manager (Alg. 5.2, §5.2.1) is SMDP Q-learning
over x with ε-greedy choice (ε linear over the run, Table 5.1: 0.05 -> 0.005; ties toward the option whose
target abstract state has seen the fewest env steps, ``manager_ties`` 'visits', not in the thesis, or at random):

    Q(x, o) ← Q(x, o) + α [R + γ^k (1 − term) max_o' Q(x', o') − Q(x, o)],   R = Σ_{t<k} γ^t r_t

with α = ``inv_q_lr``, γ = ``q_gamma`` per env step, r the env reward (plus γ^k β_m/√N(x') when the option ends
alive, ``inv_manager_bonus``, default 0, not in the thesis), k the option's duration; a
transition that solved another option's subtask (x' = (z', s) or (z, s')) also updates that option
(hindsight at the manager, as at the workers). Workers:
``invariant_workers`` (SIL, loss 5.3, eqs. 5.1, 5.2, count bonus, hindsight relabelling).
"""
from __future__ import annotations

from typing import Any, Callable, Hashable

import numpy as np

from madrep.agents.common import Boundary, option_policy, run_episode
from madrep.agents.common import greedy_fewest_ties, greedy_random_ties
from madrep.agents.sil import VisitCounts

from .invariant_workers import CUT, NEUTRAL, SUCCESS, TIMEOUT, WRONG, SILWorkers, Trajectory, controllability

Region = tuple[int, ...]
TaskState = tuple[int, ...]
EXPLORE, REGION, TASK = "explore", "region", "task"


def grid_region(obs: np.ndarray, d: int) -> Region:
    """Fig. 5.2: the oracle compression f(x, y) = (⌊x/d⌋, ⌊y/d⌋) of the location obs[0:2]."""
    return (int(obs[0] // d), int(obs[1] // d))


def abstract_state(obs: np.ndarray, d: int) -> tuple[Region, TaskState]:
    """x = (z, s): the region of the location and the task state (the rest of the observation, rounded)."""
    return grid_region(obs, d), tuple(int(round(float(v))) for v in obs[2:])


class InvariantSMDP:
    """The discovered task SMDP (Alg. 5.1, 5.2): regions Z, options O ∪ O^T and what applies where."""

    def __init__(self) -> None:
        self.regions: list[Region] = []
        self.kind: list[str] = []  # per option id
        self.src: list[Region] = []
        self.dst: list[Hashable] = []  # z' (region option), s' (task option), None (exploration)
        self.from_task: list[TaskState | None] = []
        self.explore_of: dict[Region, int] = {}
        self.region_opt: dict[tuple[Region, Region], int] = {}
        self.task_opt: dict[tuple[Region, TaskState, TaskState], int] = {}
        self.of_region: dict[Region, list[int]] = {}
        self.of_task: dict[tuple[Region, TaskState], list[int]] = {}

    def _new(self, kind: str, z: Region, target: Hashable, s: TaskState | None) -> int:
        self.kind.append(kind)
        self.src.append(z)
        self.dst.append(target)
        self.from_task.append(s)
        return len(self.kind) - 1

    def add_region(self, z: Region) -> bool:
        """Z ← Z ∪ {z}, O ← O ∪ {o_z^e} when z is new; whether it was."""
        if z in self.explore_of:
            return False
        self.regions.append(z)
        self.explore_of[z] = self._new(EXPLORE, z, None, None)
        self.of_region[z] = []
        return True

    def add_region_option(self, z: Region, z2: Region) -> tuple[int, bool]:
        k = self.region_opt.get((z, z2))
        if k is not None:
            return k, False
        k = self.region_opt[(z, z2)] = self._new(REGION, z, z2, None)
        self.of_region[z].append(k)
        return k, True

    def add_task_option(self, z: Region, s: TaskState, s2: TaskState) -> tuple[int, bool]:
        k = self.task_opt.get((z, s, s2))
        if k is not None:
            return k, False
        k = self.task_opt[(z, s, s2)] = self._new(TASK, z, s2, s)
        self.of_task.setdefault((z, s), []).append(k)
        return k, True

    def available(self, z: Region, s: TaskState) -> list[int]:
        """The options applicable in x = (z, s): o_z^e, every o_{z,z'}, every o_z^{s,s'}."""
        return [self.explore_of[z], *self.of_region[z], *self.of_task.get((z, s), ())]

    def drop_task_options(self) -> list[int]:
        """Forget O^T (a new task has new task options); returns their ids."""
        gone = list(self.task_opt.values())
        self.task_opt, self.of_task = {}, {}
        return gone

    def graph(self) -> dict[str, Any]:
        live = set(self.explore_of.values()) | set(self.region_opt.values()) | set(self.task_opt.values())
        return {
            "regions": [{"id": i, "key": list(z)} for i, z in enumerate(self.regions)],
            "options": [{"id": k, "kind": self.kind[k], "from": list(self.src[k]), "task_from": None if self.from_task[k] is None else list(self.from_task[k]),
                         "to": None if self.dst[k] is None else list(self.dst[k])} for k in sorted(live)],
            "edges": sorted([list(a), list(b)] for a, b in self.region_opt),
        }


class InvariantHRL:
    """Manager (SMDP Q-learning over (region, task state)) and SIL workers, one per option."""

    def __init__(self, env: Any, cfg: Any, seed: int) -> None:
        self.cfg, self.d = cfg, int(cfg.cell)
        self.n_actions = int(env.action_space.n)
        self.smdp = InvariantSMDP()
        self.workers = SILWorkers(env.observation_space, self.n_actions, cfg, seed)
        self.rng = np.random.default_rng([seed, 51])
        self.q: dict[tuple, dict[int, float]] = {}
        self.counts = VisitCounts(cfg.count_beta)
        self.pending: list[tuple[int, Trajectory, list[bool]]] = []  # eq. 5.2: successes await K more options
        self.eps = float(cfg.inv_eps[0])
        self.visits: dict[tuple, int] = {}  # env steps spent in each abstract state (manager_ties="visits")
        self.arrivals: dict[tuple, int] = {}  # option ends alive in each abstract state (inv_manager_bonus)
        self.outcomes: dict[int, dict[str, int]] = {}  # per option: how its runs ended (option_graph.json), over every task

    @classmethod
    def create(cls, env: Any, cfg: Any, seed: int) -> "InvariantHRL":
        return cls(env, cfg, seed)

    def new_task(self) -> None:
        """Transfer (§5.3.2): keep Z, the region options and their workers; reset the manager (values and, unless
        ``inv_keep_visits``, its tie-break visit counts) and O^T."""
        self.workers.drop(self.smdp.drop_task_options())
        self.q, self.pending, self.arrivals = {}, [], {}
        self.counts = VisitCounts(self.cfg.count_beta)
        if not self.cfg.inv_keep_visits:  # the manager's tie-break counts go with its values
            self.visits = {}

    # ------------------------------------------------------------------ manager
    def _values(self, x: tuple, opts: list[int]) -> np.ndarray:
        qx = self.q.get(x, {})
        return np.array([qx.get(o, 0.0) for o in opts])

    def get_option(self, x: tuple, greedy: bool = False) -> int:
        """GETOPTION: ε-greedy over the options applicable in x on Q (ties at random, or with ``manager_ties`` 'visits'
        toward the option whose target abstract state has seen the fewest env steps)."""
        opts = self.smdp.available(*x)
        if not greedy and self.rng.random() < self.eps:
            return opts[int(self.rng.integers(len(opts)))]
        if self.cfg.manager_ties == "visits" and not greedy:
            def target_visits(best: np.ndarray) -> np.ndarray:
                return np.array([self.visits.get(self._target(o, x), 0) for o in np.asarray(opts)[best]])

            return opts[greedy_fewest_ties(self._values(x, opts), target_visits, self.rng)]
        return opts[greedy_random_ties(self._values(x, opts), self.rng)]

    def _target(self, o: int, x: tuple) -> tuple:
        """The abstract state option ``o`` started in ``x`` aims at: (z', s), (z, s'), x itself (exploration)."""
        kind = self.smdp.kind[o]
        return (self.smdp.dst[o], x[1]) if kind == REGION else ((x[0], self.smdp.dst[o]) if kind == TASK else x)

    def update_manager(self, x: tuple, o: int, ret: float, discount: float, x2: tuple, terminated: bool) -> None:
        """UPDATEPOLICY: the SMDP Q-learning step of the module docstring."""
        nxt = 0.0 if terminated else float(self._values(x2, self.smdp.available(*x2)).max())
        qx = self.q.setdefault(x, {})
        old = qx.get(o, 0.0)
        qx[o] = old + self.cfg.inv_q_lr * (ret + discount * nxt - old)

    def manager_bonus(self, x2: tuple, terminated: bool) -> float:
        """``inv_manager_bonus`` β_m (not in the thesis): β_m/√N(x') for an option that ended alive in x', N(x') counting
        such ends (this one included); 0 on a terminal step (a lost life earns no novelty) and when β_m = 0."""
        if not self.cfg.inv_manager_bonus or terminated:
            return 0.0
        n = self.arrivals[x2] = self.arrivals.get(x2, 0) + 1
        return float(self.cfg.inv_manager_bonus / np.sqrt(n))

    # ------------------------------------------------------------------ options
    def _act(self, o: int, obs: np.ndarray, greedy: bool = False) -> int:
        if self.smdp.kind[o] == EXPLORE:
            return int(self.rng.integers(self.n_actions))
        return self.workers.act(o, obs, greedy)

    def _outcome(self, o: int, x: tuple, x2: tuple, terminated: bool, timed_out: bool) -> str:
        kind, (z, s), (z2, s2) = self.smdp.kind[o], x, x2
        if x2 == x:
            return WRONG if terminated else (TIMEOUT if timed_out else CUT)
        if kind == EXPLORE:
            return SUCCESS
        if kind == REGION:
            return SUCCESS if z2 == self.smdp.dst[o] else (WRONG if z2 != z else NEUTRAL)
        return SUCCESS if s2 == self.smdp.dst[o] else WRONG

    def _discover(self, x: tuple, x2: tuple) -> int | None:
        """Alg. 5.1 lines 5-10 and Alg. 5.2 lines 8-13; the option whose subtask this transition solved."""
        (z, s), (z2, s2) = x, x2
        if z2 != z:
            self.smdp.add_region(z2)
            k, new = self.smdp.add_region_option(z, z2)
        elif s2 != s:
            k, new = self.smdp.add_task_option(z, s, s2)
        else:
            return None
        if new:
            self.workers.add(k)
        return k

    def end_option(self, o: int, traj: Trajectory, x: tuple, x2: tuple, ret: float, discount: float, terminated: bool, timed_out: bool) -> str:
        """The end of RUNOPTION: discover, update the manager, update / relabel the workers, eq. 5.2."""
        outcome = self._outcome(o, x, x2, terminated, timed_out)
        ends = self.outcomes.setdefault(o, {})
        ends[outcome] = ends.get(outcome, 0) + 1
        reached = self._discover(x, x2)
        ret = ret + discount * self.manager_bonus(x2, terminated)
        self.update_manager(x, o, ret, discount, x2, terminated)
        if reached is not None and reached != o:  # the same SMDP transition, relabelled: the option whose subtask it solved
            self.update_manager(x, reached, ret, discount, x2, terminated)
        for p in self.pending:
            p[2].append(outcome == SUCCESS)
        kind = self.smdp.kind[o]
        if kind != EXPLORE:
            if self.cfg.controllability and kind == REGION and outcome == SUCCESS:
                self.pending.append((o, traj, []))
            else:
                self.workers.finish(o, traj, outcome)
        if reached is not None and reached != o:
            self.workers.relabel(reached, traj)
        self._resolve(self.cfg.controllability_k)
        return outcome

    def _resolve(self, k: int, lost: bool = False) -> None:
        """Finish the successful region options that have K later options counted (all of them when k = 0, at the
        episode's end; ``lost``: it ended in a lost life, whose missing options count as failures, eq. 5.2)."""
        keep = []
        lost = lost and self.cfg.inv_rho_end == "fail"
        for o, traj, flags in self.pending:
            if len(flags) >= k or k == 0:
                if o in self.workers.agents:
                    self.workers.finish(o, traj, SUCCESS, controllability(flags, self.cfg.controllability_k, lost))
            else:
                keep.append((o, traj, flags))
        self.pending = keep

    # ------------------------------------------------------------------ learning
    def learn(self, env: Any, steps: int, on_episode: Callable[[int, float, int], None] | None = None, *, seed: int = 0,
              start: int = 0, boundary: Boundary | None = None) -> None:
        """Algorithms 5.1-5.3 for ``steps`` env steps; ``on_episode(step, return, length)`` after every episode."""
        cfg, gamma = self.cfg, self.cfg.q_gamma
        eps0, eps1 = float(cfg.inv_eps[0]), float(cfg.inv_eps[-1])
        obs, _ = env.reset(seed=seed if start == 0 else None)
        x = abstract_state(obs, self.d)
        self.smdp.add_region(x[0])
        o, ep_ret, ep_len = None, 0.0, 0
        for step in range(start + 1, steps + 1):
            if o is None:
                self.eps = eps0 + (eps1 - eps0) * (step - 1) / max(1, steps - 1)
                o, traj, ret, disc = self.get_option(x), Trajectory(), 0.0, 1.0
            a = self._act(o, obs)
            obs2, r, term, trunc, _ = env.step(a)
            traj.add(obs, a, self.counts.visit(obs2), obs2)
            ret, disc = ret + disc * r, disc * gamma
            ep_ret, ep_len = ep_ret + r, ep_len + 1
            x2 = abstract_state(obs2, self.d)
            self.visits[x2] = self.visits.get(x2, 0) + 1
            if x2 != x or term or trunc or len(traj) >= cfg.option_limit:
                outcome = self.end_option(o, traj, x, x2, ret, disc, term, len(traj) >= cfg.option_limit)
                o = None
            obs, x = obs2, x2
            if term or trunc:
                self._resolve(0, lost=term and outcome == WRONG)  # a lost life (a terminal step never times out), not the goal
                if on_episode is not None:
                    on_episode(step, ep_ret, ep_len)
                if boundary is not None:
                    boundary(step)
                obs, _ = env.reset()
                x = abstract_state(obs, self.d)
                self.smdp.add_region(x[0])
                o, ep_ret, ep_len = None, 0.0, 0

    # ------------------------------------------------------------------ greedy policy
    def act(self, obs: np.ndarray, option: int | None = None) -> tuple[int, int]:
        """The final hierarchical policy: greedy manager, workers sampling their policies (an argmax worker
        can push into a wall until its time-out, and the greedy manager then picks it again); returns
        (action, running option): pass the option back until the abstract state changes."""
        x = abstract_state(obs, self.d)
        if x[0] not in self.smdp.explore_of:
            return int(self.rng.integers(self.n_actions)), -1
        if option is None or option < 0:
            option = self.get_option(x, greedy=True)
        return self._act(option, obs), option

    def greedy_episode(self, env: Any, seed: int | None = None) -> tuple[float, int]:
        """One episode of :meth:`act`, the option passed back until the abstract state changes: (return, length)."""
        policy = option_policy(lambda obs, x, o: self.act(obs, o), lambda obs, info: abstract_state(obs, self.d), self.cfg.option_limit)
        return run_episode(env, policy, seed)

    def option_graph(self) -> dict[str, Any]:
        """The discovered SMDP, each option with ``outcomes``: how its runs ended (success, wrong, timeout, neutral, cut;
        §5.3.3's "successful transitions between regions" is the success share of the region options)."""
        g = self.smdp.graph()
        for opt in g["options"]:
            opt["outcomes"] = dict(sorted(self.outcomes.get(opt["id"], {}).items()))
        return g
