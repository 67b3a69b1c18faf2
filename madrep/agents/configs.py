"""Config of ``madrep train-agent`` (torch-free, so the command line builds without torch).

One dataclass for every agent. Each field declares the agents whose code reads it (``agents=``);
``madrep train-agent`` refuses a field given for another agent and groups ``--help`` by agent
(:func:`help_panel`). The defaults are madrep's measured best; where they depart from the thesis
the help says so, and ``--preset thesis`` (:mod:`madrep.agents.presets`) gives the thesis' values.
"""
from __future__ import annotations

import types
from dataclasses import dataclass
from typing import Any

from madrep.config import field_default, option, seed_option, threads_option
from madrep.stopping import checkpoint_option

AGENTS = ("q", "skill-smdp", "hrl", "hrl-transfer", "ddqn-per", "sil", "sil-exp", "invariant-hrl")
PRESETS = ("none", "thesis")

HRL = ("hrl", "hrl-transfer")
DDQN = (*HRL, "ddqn-per")  # the DDQN-PER workers of hrl and the flat baseline with the same hyper-parameters
SIL = ("sil", "sil-exp", "invariant-hrl")  # A2C + SIL networks (invariant-hrl: its workers)
TABULAR = ("q", "skill-smdp")

# --help panels, smallest first: an option sits in the first panel whose agents include all of its own
PANELS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("hrl-transfer (§6.2.3)", ("hrl-transfer",)),
    ("skill-smdp (ch. 7)", ("skill-smdp",)),
    ("invariant-hrl (ch. 5)", ("invariant-hrl",)),
    ("hrl, hrl-transfer: manager (ch. 6, Alg. 6.1)", HRL),
    ("Tabular Q-learning: q, skill-smdp, the invariant-hrl manager", (*TABULAR, "invariant-hrl")),
    ("DDQN-PER: the hrl workers, ddqn-per, the skill-smdp options (Table 6.1)", (*DDQN, "skill-smdp")),
    ("SIL: sil, sil-exp, the invariant-hrl workers (Table 5.1)", SIL),
    ("Shared by several agents", AGENTS),
)


def help_panel(agents: tuple[str, ...]) -> str:
    """The --help panel of an option that applies to ``agents`` ("Options", typer's own panel of --env,
    --out, ..., for the options of every agent)."""
    if set(agents) == set(AGENTS):
        return "Options"
    return next(title for title, members in PANELS if set(agents) <= set(members))


def agent_option(default: Any, help: str, *, agents: tuple[str, ...] = AGENTS, **kw: Any) -> Any:
    """:func:`madrep.config.option` of the agents whose code reads the field (``madrep.cli.agents`` refuses
    the option for any other agent)."""
    return for_agents(option(default, help, **kw), agents)


def for_agents(f: Any, agents: tuple[str, ...] = AGENTS) -> Any:
    """The config field ``f`` (from :func:`madrep.config.option`) read by ``agents``; its help starts with
    them unless every agent reads it."""
    unknown = set(agents) - set(AGENTS)
    assert not unknown, unknown
    agents = tuple(a for a in AGENTS if a in agents)
    help = f.metadata["help"] if agents == AGENTS else f"{', '.join(agents)}: {f.metadata['help']}"
    f.metadata = types.MappingProxyType({**f.metadata, "help": help, "agents": agents})
    return f


@dataclass
class AgentConfig:
    """Online agents on a grid world; the losses are in each agent's module docstring.

    q / skill-smdp (§7.4): tabular (SMDP) Q-learning, ε ← ε·eps_decay after every env step.
    hrl (§6.2, Alg. 6.1): manager = value iteration over the discovered task SMDP (rewards eq. 6.3,
    option transitions deterministic); workers = one DDQN-PER per option o_{z,z'} with reward
    r(s, a, s') + 1[g(s') = z'], terminating when g(s') != z (§6.1.2).
    ddqn-per: the flat baseline with the workers' hyper-parameters (Table 6.2: "same as worker").
    sil / sil-exp: A2C + SIL loss (eq. 2.38); sil-exp adds the count bonus β/√N(s) (§5.3.1).
    invariant-hrl (ch. 5, Algs 5.1-5.3): regions f(x, y) = (⌊x/d⌋, ⌊y/d⌋); manager = SMDP
    Q-learning over (region, task state); workers = SIL (loss 5.3) on the option rewards of
    eq. 5.1 + β/√N(s), failed options relabelled in hindsight; --controllability adds ρ = G/K (eq. 5.2).
    """

    agent: str = agent_option("hrl", "Agent: q (flat tabular Q-learning) | skill-smdp (ch. 7) | hrl | hrl-transfer (ch. 6) | ddqn-per | sil (flat) | "
                              "sil-exp (SIL + count bonus, §5.3.1) | invariant-hrl (ch. 5).", choices=AGENTS)
    preset: str = agent_option("none", "Settings to start from: none (madrep's defaults, its measured best) or thesis (the thesis' "
                               "hyper-parameters for --agent: Tables 5.1, 6.1, 6.2 and §7.4, madrep.agents.presets.thesis_preset; Python: preset_config); "
                               "options given on the command line override the preset.", choices=PRESETS)
    steps: int = agent_option(20_000, "Environment steps (the thesis runs 100000 iterations).", minimum=1)
    seed: int = for_agents(seed_option())
    partition: str = agent_option("", "A train-partition or train-compression run giving g(obs) -> region, or 'known' for the world's own "
                                  "rooms / has-key flag (an oracle); none: no partition.", agents=HRL, words={"none": ""})
    threads: int = for_agents(threads_option())
    checkpoint_every: float = for_agents(checkpoint_option())
    # tabular Q-learning (FLAT and the Skill-SMDP level), §7.4
    q_lr: float = agent_option(0.1, "Tabular Q-learning step size.", agents=TABULAR, minimum=1e-9)
    q_gamma: float = agent_option(0.99, "Tabular discount (invariant-hrl: of the manager's SMDP Q-learning).", agents=(*TABULAR, "invariant-hrl"),
                                  minimum=0.0, below=1.0)
    eps_decay: float = agent_option(0.9995, "Epsilon <- epsilon * eps_decay after every env step (§7.4).", agents=TABULAR, minimum=0.0)
    eps_min: float = agent_option(0.01, "Smallest epsilon of the tabular agents and the workers.", agents=(*TABULAR, *DDQN), minimum=0.0)
    # workers / DDQN-PER (Table 6.1)
    hidden: tuple[int, ...] = agent_option((64, 64), "MLP hidden layers of the workers, DDQN-PER, the skill-smdp options and the SIL "
                                           "networks for vector observations (images: Table 6.1's CNN).", agents=AGENTS[1:],
                                           minimum=1)
    lr: float = agent_option(1e-3, "Adam learning rate of the workers / DDQN-PER / the skill-smdp option network.", agents=(*DDQN, "skill-smdp"),
                             minimum=1e-12)
    gamma: float = agent_option(0.95, "Discount of the workers / DDQN-PER / SIL networks (Table 6.1).", agents=AGENTS[1:], minimum=0.0, below=1.0)
    batch_size: int = agent_option(100, "Worker / DDQN batch size (Table 6.1).", agents=DDQN, minimum=1)
    buffer_size: int = agent_option(50_000, "Replay capacity per worker (Table 6.1: 5e5; 5e4 is more than a 100k-step run fills per option).",
                                    agents=(*DDQN, "skill-smdp"), minimum=1)
    tau: float = agent_option(0.05, "Polyak rate of the target network (Table 6.1).", agents=(*DDQN, "skill-smdp"), minimum=1e-9, below=1.0 + 1e-9)
    worker_eps_decay: float = agent_option(0.9998, "Worker / DDQN epsilon decay per step the worker acts (Table 6.1).", agents=DDQN, minimum=0.0)
    per_alpha: float = agent_option(0.6, "PER exponent alpha (Tables 5.1, 6.1).", agents=(*DDQN, *SIL), minimum=0.0)
    per_beta: float = agent_option(0.1, "PER bias correction beta (Table 6.1; Table 5.1: 0.4).", agents=(*DDQN, *SIL), minimum=0.0)
    learning_starts: int = agent_option(100, "Transitions a worker holds before it trains.", agents=(*DDQN, "skill-smdp"), minimum=1)
    input_bins: int = agent_option(32, "Radial-basis features per coordinate at the input of the worker / DDQN-PER / SIL MLPs over vector "
                                   "observations: B centres spread over the observation box (the encoders' InputFeatures; not in the thesis, "
                                   "whose workers see images; measured faster on NineRooms2/3 for hrl and ddqn-per); none: the raw, "
                                   "scaled coordinates.", agents=(*DDQN, *SIL), words={"none": 0}, minimum=1)
    # manager (Table 6.1)
    manager_gamma: float = agent_option(0.95, "Manager discount per option (Table 6.1).", agents=HRL, minimum=0.0, below=1.0)
    manager_eps_decay: float = agent_option(0.995, "Manager epsilon decay (Table 6.1), per --manager-eps-per unit.", agents=HRL, minimum=0.0)
    manager_eps_per: str = agent_option("step", "The manager's epsilon decays once per env step, i.e. per iteration of Algorithm 6.1 (the "
                                        "unit of the thesis' budgets and of the workers' decay), or once per option choice ('option').",
                                        agents=HRL, choices=("step", "option"))
    manager_eps_min: float = agent_option(0.005, "Smallest manager epsilon (Table 6.1 gives none; Table 5.1's manager epsilon ends at 0.005).",
                                          agents=HRL, minimum=0.0)
    manager_ties: str = agent_option("visits", "How the manager breaks ties among equal-valued options (before the first reward all values "
                                     "are 0): 'visits' (toward the option whose target, a region for hrl, an abstract state (z', s) / (z, s') "
                                     "for invariant-hrl, its own for the exploration option, has seen the fewest env steps; count-based, not in "
                                     "the thesis; once values differ it changes nothing; hrl on NineRooms3 found its goal in 2 of 2 seeds "
                                     "instead of 0) or 'random' (the thesis' epsilon-greedy).", agents=(*HRL, "invariant-hrl"),
                                     old=("--inv-ties",), choices=("visits", "random"))
    worker_updates: str = agent_option("region", "Which workers take a DDQN-PER step after each env step: 'region' (every option of the "
                                       "current region; each holds the transition, hindsight relabelled, §6.2.2) or 'active' (only the "
                                       "running option's, TRAINOPTION of Alg. 6.1 read literally; exploration trains one option of the region).",
                                       agents=HRL, choices=("region", "active"))
    worker_eps_per: str = agent_option("update", "The workers' shared epsilon decays by --worker-eps-decay once per worker gradient step "
                                       "('update': with --worker-updates region about 1-3 per env step, as many as workers learn; Table 6.1 "
                                       "gives the decay without a unit) or once per env step ('step'; DDQN-PER's single learner takes one "
                                       "gradient step per env step, so both units coincide for it).", agents=HRL, choices=("update", "step"))
    # implementation only (the same floats either way, tests/test_hrl_speed.py): Python API, not command-line options
    worker_stack: bool = agent_option(True, "The DDQN-PER steps of all workers of a region (--worker-updates region) run as one stacked "
                                      "numpy update instead of one call per worker: the same batches and the same floats, fewer numpy calls.",
                                      agents=HRL, cli=False)
    worker_obs_table: bool = agent_option(True, "The workers' memories hold ids of distinct observations whose mapped inputs (scaled "
                                          "coordinates, radial-basis features) are computed once, instead of re-mapping every batch: the same "
                                          "floats, one stored row per distinct observation (vector observations).", agents=HRL, cli=False)
    option_steps: int = agent_option(20, "Budget of env steps of one option (exploration and region transitions; the thesis sets none: 50 let "
                                     "one exploration option eat a 40-step KeyDoor episode, 20 measured faster on NineRooms2/3).",
                                     agents=(*HRL, "skill-smdp"), minimum=1)
    # hrl-transfer (§6.2.3)
    pretrain_env: str = agent_option("NineRooms0-v0", "Reward-free world the options are pretrained on.", agents=("hrl-transfer",))
    pretrain_steps: int = agent_option(20_000, "Pretraining steps (manager explores only).", agents=("hrl-transfer",), minimum=0)
    task_steps: int = agent_option(0, "Env steps on each world of --transfer; auto: --steps.",
                                   agents=("hrl-transfer", "sil-exp", "invariant-hrl"), words={"auto": 0}, minimum=1)
    # skill-smdp (§7.2, §7.4)
    threshold: float = agent_option(6.0, "Centroid distance threshold d_t (Algorithm 7.1), in --distance-threshold-unit units.",
                                    agents=("skill-smdp",), flag="--distance-threshold", old=("--threshold",), minimum=0.0)
    threshold_unit: str = agent_option("step", "Unit of --distance-threshold: 'step' (the learned length of one step, the mean d_MAD(s_t, s_t+1) "
                                       "over the dataset, re-measured after each retraining: loss 7.11 on random-walk data overestimates "
                                       "MAD, about 2x at mad_gamma 0.9, and this calibrates d_t to it) or 'learned' (raw learned-distance "
                                       "units, compared with d_MAD as Algorithm 7.1 does).", agents=("skill-smdp",),
                                       flag="--distance-threshold-unit", old=("--threshold-unit",), choices=("step", "learned"))
    refine: str = agent_option("add", "Alg. 7.1's 'Refine C' after each retraining of d_MAD: 'add' (visited states, in first-visit order, "
                               "farther than d_t from every centroid under the retrained d_MAD join C), 'farthest' (C re-chosen by "
                               "farthest-first traversal of the visited states from the initial state, a d_t-cover whose centroids sit at "
                               "the explored extremes; options re-derived from the stored region changes) or 'off'.",
                               agents=("skill-smdp",), choices=("add", "farthest", "off"))
    option_goal: str = agent_option("centroid", "Where an option o_{c,c'} ends and what its reward (eq. 7.14) pays: 'region' (entering c''s "
                                    "region, the thesis) or 'centroid' (reaching the centroid state c' itself; eq. 7.14 with the centroid for "
                                    "its region).", agents=("skill-smdp",), choices=("region", "centroid"))
    option_bins: int = agent_option(32, "Radial-basis features per coordinate of (s, c) at the option network's input (as --input-bins for "
                                    "the workers; not in the thesis); none: the raw scaled coordinates.", agents=("skill-smdp",),
                                    flag="--option-input-bins", old=("--option-bins",), words={"none": 0}, minimum=1)
    train_every: int = agent_option(100, "Env steps between training rounds (--mad-updates steps of d_MAD, Refine C, --option-updates steps "
                                    "of the options), each at the end of the episode in which they pass (1: after every episode, Alg. 7.1).",
                                    agents=("skill-smdp",), minimum=1)
    option_updates: int = agent_option(50, "DDQN steps of the option network per training round (batch --option-batch-size).",
                                       agents=("skill-smdp",), minimum=0)
    option_batch: int = agent_option(128, "Hindsight-relabelled transitions per DDQN step of the option network.", agents=("skill-smdp",),
                                     flag="--option-batch-size", old=("--option-batch",), minimum=1)
    intra_option: str = agent_option("primitive", "Intra-option Q-learning (Sutton, Precup & Singh 1999) on each env step: 'primitive' "
                                     "(the primitive action an option takes updates Q(s, a)) or 'all' (also every option whose policy takes "
                                     "that action in s: Q(s, o) += alpha (r + gamma U(s', o) - Q(s, o)), U = Q(s', o), or max_b Q(s', b) where "
                                     "o ends).", agents=("skill-smdp",), choices=("primitive", "all"))
    q_replay: int = agent_option(50, "Minibatches of --option-batch-size stored transitions replayed per training round through the one-step "
                                 "Q-learning update of their primitive action (and of the consistent options with --intra-option all), so "
                                 "that the primitive values reach the shortest path's and beat the options that detour; not in the thesis "
                                 "(FLAT replays nothing); 0: no replay.", agents=("skill-smdp",), minimum=0)
    smdp_ties: str = agent_option("visits", "How epsilon-greedy over A u O breaks ties among equal values while learning (all values are 0 "
                                  "before the first reward): 'visits' (toward the column whose target region, a primitive action's own "
                                  "region, has seen the fewest env steps; count-based, not in the thesis, as --manager-ties of hrl; "
                                  "EmptyGridWorld found its goal in 5 of 5 seeds instead of 4) or 'random' (the thesis); the final greedy "
                                  "policy breaks ties at random either way.", agents=("skill-smdp",), choices=("visits", "random"))
    mad_updates: int = agent_option(20, "Gradient steps of loss 7.11 on the growing dataset per training round (--train-every).",
                                    agents=("skill-smdp",), minimum=0)
    mad_batch: int = agent_option(128, "Pairs per MAD gradient step.", agents=("skill-smdp",), flag="--mad-batch-size",
                                  old=("--mad-batch",), minimum=1)
    mad_gamma: float = agent_option(0.9, "Gamma of the gamma^d_TD weight of loss 7.11 (0.9 keeps it closer to the shortest d_TD).",
                                    agents=("skill-smdp",), minimum=0.0, below=1.0 + 1e-9)
    # sil (Oh et al. 2018; Tables 5.1, 6.2)
    sil_lr: float = agent_option(7e-4, "Adam learning rate (Table 5.1).", agents=SIL, minimum=1e-12)
    sil_n_steps: int = agent_option(6, "A2C steps per iteration (Table 5.1).", agents=SIL, minimum=1)
    sil_entropy: float = agent_option(0.01, "Entropy regularisation alpha (Table 5.1).", agents=SIL, minimum=0.0)
    sil_updates: int = agent_option(4, "SIL updates per iteration M (Table 5.1).", agents=("sil", "sil-exp"), minimum=0)
    sil_batch: int = agent_option(512, "SIL batch size (Table 5.1).", agents=SIL, flag="--sil-batch-size", old=("--sil-batch",), minimum=1)
    sil_value_weight: float = agent_option(0.01, "SIL value-loss weight beta^sil (Table 5.1).", agents=SIL, minimum=0.0)
    sil_buffer: int = agent_option(10_000, "SIL replay capacity (Table 5.1).", agents=SIL, flag="--sil-buffer-size", old=("--sil-buffer",),
                                   minimum=1)
    sil_backend: str = agent_option("numpy", "Networks over vector observations: 'numpy' (the A2C and SIL gradients by hand, "
                                    "madrep.agents.numpy_ac; the same losses and initial weights, ~4x faster; the floats round differently, "
                                    "so curves differ from torch's) or 'torch' (autograd; images always).", agents=SIL, choices=("numpy", "torch"))
    # sil-exp / invariant-hrl (ch. 5, Table 5.1)
    count_beta: float = agent_option(0.2, "Beta of the count-based bonus beta/sqrt(N(s)) (Table 5.1; invariant-hrl: of its workers).",
                                     agents=("sil-exp", "invariant-hrl"), minimum=0.0)
    cell: int = agent_option(6, "d of the oracle compression f(x, y) = (floor(x/d), floor(y/d)) of the location obs[0:2] (Fig. 5.2); the "
                             "rest of the observation is the task state (6: the four rooms of KeyDoorTreasure, 2 x 2 regions).",
                             agents=("invariant-hrl",), minimum=1)
    option_limit: int = agent_option(100, "Time limit of one option in env steps (§5.1.3: 100; a time-out pays -0.1).", agents=("invariant-hrl",),
                                     minimum=1)
    inv_eps: tuple[float, ...] = agent_option((0.05, 0.005), "Manager epsilon-greedy, linear from the first to the second value over --steps "
                                              "(Table 5.1).", agents=("invariant-hrl",))
    inv_q_lr: float = agent_option(0.5, "Step size alpha of the manager's SMDP Q-learning (not in Table 5.1; 0.1 propagated the sparse "
                                   "treasure too slowly at 30k steps).", agents=("invariant-hrl",), minimum=1e-9)
    inv_keep_visits: bool = agent_option(False, "With --transfer: keep the manager's --manager-ties visit counts across tasks instead of "
                                         "resetting them with the manager's values (resetting, KeyDoorTreasure1 -> 2 reached 2.7 sooner in 2 "
                                         "of 2 seeds).", agents=("invariant-hrl",))
    inv_sil_returns: str = agent_option("option", "Returns of the workers' SIL replay: 'option' (of eq. 5.1 (+ rho) alone: a success is "
                                        "imitated for how soon it reached the target; the bonus still drives A2C; not in the thesis) or "
                                        "'bonus' (of eq. 5.1 + beta/sqrt(N(s')), the A2C rewards; its successes wandered ~4x the shortest "
                                        "path).", agents=("invariant-hrl",), choices=("option", "bonus"))
    inv_manager_bonus: float = agent_option(0.0, "beta_m of a count bonus beta_m/sqrt(N(x')) added to the manager's SMDP reward when an "
                                            "option ends alive in abstract state x' (N: option ends there so far; none on a terminal step), "
                                            "so novelty propagates to the frontier and options that kill or time out lose value (not in the "
                                            "thesis: its manager learns from the task reward alone; 0 = off).", agents=("invariant-hrl",),
                                            minimum=0.0)
    inv_sil_updates: int = agent_option(4, "SIL updates of a worker per sil_n_steps steps of its option, run when the option ends (Table 5.1: "
                                        "HRL M in [1, 4]).", agents=("invariant-hrl",), minimum=0)
    controllability: bool = agent_option(False, "Add rho = G/K (eq. 5.2) to a region option's success reward, G the successes among the "
                                         "K options run after it (HRL-CO).", agents=("invariant-hrl",))
    controllability_k: int = agent_option(10, "Horizon K of eq. 5.2 (the thesis: 10).", agents=("invariant-hrl",), minimum=1)
    inv_rho_end: str = agent_option("fail", "With --controllability, eq. 5.2 when the episode ends before K options followed a success: "
                                    "'fail' (a lost life: the options that never ran count as failures, K stays fixed as in the thesis; a "
                                    "time limit or the goal: K = the options that followed) or 'followed' (K = the options that followed in "
                                    "every case; it scored a success followed by a fall through two regions to its death 2/3).",
                                    agents=("invariant-hrl",), choices=("fail", "followed"))
    transfer: str = agent_option("auto", "Worlds learned before --env, in order, --task-steps each: hrl-transfer (§6.2.3) after pretraining "
                                 "on --pretrain-env, the SMDP and workers carried over, manager values reset per world; invariant-hrl "
                                 "(Fig. 5.6) with the same --env-kwargs, regions and region options kept, manager and task options "
                                 "reset; sil-exp with the replay cleared. auto: NineRooms1-v0,NineRooms2-v0 for hrl-transfer, none for "
                                 "the others; none: --env alone.", agents=("hrl-transfer", "sil-exp", "invariant-hrl"),
                                 old=("--tasks",), words={"auto": "auto", "none": ""})


HRL_TRANSFER_TASKS = "NineRooms1-v0,NineRooms2-v0"  # §6.2.3: NineRooms1 and 2 before NineRooms3


def transfer_worlds(cfg: AgentConfig) -> list[str]:
    """The worlds ``cfg.agent`` learns before its env (``--transfer``, ``auto`` resolved)."""
    text = (HRL_TRANSFER_TASKS if cfg.agent == "hrl-transfer" else "") if cfg.transfer == "auto" else cfg.transfer
    return [t.strip() for t in text.split(",") if t.strip()]


def applies(name: str, agent: str) -> bool:
    """Whether the field ``name`` of :class:`AgentConfig` is read by ``agent``'s code."""
    return agent in AgentConfig.__dataclass_fields__[name].metadata["agents"]


def set_for_another_agent(cfg: AgentConfig, names: tuple[str, ...]) -> list[str]:
    """The fields among ``names`` set although ``cfg.agent`` does not read them (not their default nor a word's value such as none)."""
    fields, out = AgentConfig.__dataclass_fields__, []
    for n in names:
        if not applies(n, cfg.agent) and getattr(cfg, n) not in (field_default(fields[n]), *fields[n].metadata.get("words", {}).values()):
            out.append(n)
    return out
