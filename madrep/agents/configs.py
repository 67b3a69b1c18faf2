"""Config of ``madrep train-agent`` (torch-free, so the command line builds without torch).

One dataclass for every agent: the fields an agent does not use are recorded but ignored. The
defaults are the thesis' (Tables 6.1, 6.2; §7.4) unless a comment says otherwise.
"""
from __future__ import annotations

from dataclasses import dataclass

from madrep.config import option

AGENTS = ("q", "skill-smdp", "hrl", "hrl-transfer", "ddqn-per", "sil", "sil-exp", "invariant-hrl")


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

    agent: str = option("hrl", "Agent: q (flat tabular Q-learning) | skill-smdp (ch. 7) | hrl | hrl-transfer (ch. 6) | ddqn-per | sil (flat) | "
                        "sil-exp (SIL + count bonus, §5.3.1) | invariant-hrl (ch. 5).", choices=AGENTS)
    steps: int = option(20_000, "Environment steps (the thesis runs 100000 iterations).", minimum=1)
    seed: int = option(0, "Seed: same seed, same result on CPU.")
    partition: str = option("", "hrl: a train-partition or train-compression run giving g(obs) -> region, or 'known' for the world's own rooms / has-key flag (an oracle).")
    threads: int = option(1, "torch CPU threads (1: fastest for small MLPs).", minimum=1)
    # tabular Q-learning (FLAT and the Skill-SMDP level), §7.4
    q_lr: float = option(0.1, "Tabular Q-learning step size.", minimum=1e-9)
    q_gamma: float = option(0.99, "Tabular discount.", minimum=0.0, below=1.0)
    eps_decay: float = option(0.9995, "Tabular agents: epsilon <- epsilon * eps_decay after every env step (§7.4).", minimum=0.0)
    eps_min: float = option(0.01, "Smallest epsilon of the tabular agents and the workers.", minimum=0.0)
    # workers / DDQN-PER (Table 6.1)
    hidden: tuple[int, ...] = option((64, 64), "Worker / DDQN MLP hidden layers for vector observations (images: Table 6.1's CNN).")
    lr: float = option(1e-3, "Worker / DDQN Adam learning rate.", minimum=1e-12)
    gamma: float = option(0.95, "Worker / DDQN discount (Table 6.1).", minimum=0.0, below=1.0)
    batch_size: int = option(100, "Worker / DDQN batch size (Table 6.1).", minimum=1)
    buffer_size: int = option(50_000, "Replay capacity per worker (Table 6.1: 5e5; 5e4 is more than a 100k-step run fills per option).", minimum=1)
    tau: float = option(0.05, "Polyak rate of the target network (Table 6.1).", minimum=1e-9, below=1.0 + 1e-9)
    worker_eps_decay: float = option(0.9998, "Worker / DDQN epsilon decay per step the worker acts (Table 6.1).", minimum=0.0)
    per_alpha: float = option(0.6, "PER exponent alpha (Table 6.1).", minimum=0.0)
    per_beta: float = option(0.1, "PER bias correction beta (Table 6.1).", minimum=0.0)
    learning_starts: int = option(100, "Transitions a worker holds before it trains.", minimum=1)
    input_bins: int = option(32, "Worker / DDQN-PER / SIL MLPs over vector observations (hrl, ddqn-per, sil, sil-exp, invariant-hrl): "
                             "radial-basis features per coordinate, B centres spread over the observation box (the encoders' InputFeatures; "
                             "not in the thesis, whose workers see images; measured faster on NineRooms2/3 for hrl and ddqn-per); 0: the raw, "
                             "scaled coordinates (the earlier default).", minimum=0)
    # manager (Table 6.1)
    manager_gamma: float = option(0.95, "Manager discount per option (Table 6.1).", minimum=0.0, below=1.0)
    manager_eps_decay: float = option(0.995, "Manager epsilon decay (Table 6.1), per --manager-eps-per unit.", minimum=0.0)
    manager_eps_per: str = option("step", "hrl: the manager's epsilon decays once per env step, i.e. per iteration of Algorithm 6.1 (the unit of "
                                  "the thesis' budgets and of the workers' decay), or once per option choice ('option', the earlier default).",
                                  choices=("step", "option"))
    manager_eps_min: float = option(0.005, "Smallest manager epsilon (Table 6.1 gives none; Table 5.1's manager epsilon ends at 0.005).", minimum=0.0)
    manager_ties: str = option("visits", "hrl: how the manager breaks ties among equal-valued options (before the first reward all values are 0): "
                               "'visits' (toward the option whose target region, its own for the exploration option, has seen the fewest "
                               "env steps; count-based, not in the thesis; once values differ it changes nothing; NineRooms3 found its goal "
                               "in 2 of 2 seeds instead of 0) or 'random' (the thesis' epsilon-greedy, the earlier default).", choices=("visits", "random"))
    worker_updates: str = option("region", "hrl: which workers take a DDQN-PER step after each env step: 'region' (every option of the current "
                                 "region; each holds the transition, hindsight relabelled, §6.2.2) or 'active' (only the running option's, "
                                 "TRAINOPTION of Alg. 6.1 read literally; exploration trains one option of the region).", choices=("region", "active"))
    worker_eps_per: str = option("update", "hrl: the workers' shared epsilon decays by --worker-eps-decay once per worker gradient step "
                                 "('update': with --worker-updates region about 1-3 per env step, as many as workers learn; Table 6.1 gives the "
                                 "decay without a unit) or once per env step ('step', the earlier default; DDQN-PER's single learner takes one "
                                 "gradient step per env step, so both units coincide for it).", choices=("update", "step"))
    worker_stack: bool = option(True, "hrl: the DDQN-PER steps of all workers of a region (--worker-updates region) run as one stacked numpy "
                                "update instead of one call per worker: the same batches and the same floats, fewer numpy calls.")
    worker_obs_table: bool = option(True, "hrl: the workers' memories hold ids of distinct observations whose mapped inputs (scaled "
                                    "coordinates, radial-basis features) are computed once, instead of re-mapping every batch: the same floats, "
                                    "one stored row per distinct observation (vector observations).")
    option_steps: int = option(20, "Budget of env steps of one option (exploration and region transitions; the thesis sets none: 50 let one "
                               "exploration option eat a 40-step KeyDoor episode, 20 measured faster on NineRooms2/3).", minimum=1)
    # hrl-transfer (§6.2.3)
    pretrain_env: str = option("NineRooms0-v0", "hrl-transfer: reward-free world the options are pretrained on.")
    pretrain_steps: int = option(20_000, "hrl-transfer: pretraining steps (manager explores only).", minimum=0)
    tasks: str = option("NineRooms1-v0,NineRooms2-v0", "hrl-transfer: tasks solved before --env, in order; the SMDP and workers carry over, manager values reset per task.")
    task_steps: int = option(0, "hrl-transfer / --transfer: env steps on each earlier task (0: --steps).", minimum=0)
    # skill-smdp (§7.2, §7.4)
    threshold: float = option(6.0, "skill-smdp: centroid threshold d_t (Algorithm 7.1), in --threshold-unit units.", minimum=0.0)
    threshold_unit: str = option("step", "skill-smdp: unit of --threshold: 'step' (the learned length of one step, the mean d_MAD(s_t, s_t+1) "
                                 "over the dataset, re-measured after each retraining: loss 7.11 on random-walk data overestimates MAD, "
                                 "about 2x at mad_gamma 0.9, and this calibrates d_t to it) or 'learned' (raw learned-distance units, the earlier "
                                 "default, with --threshold 12).", choices=("step", "learned"))
    refine: str = option("add", "skill-smdp: Alg. 7.1's 'Refine C' after each retraining of d_MAD: 'add' (visited states, in first-visit "
                         "order, farther than d_t from every centroid under the retrained d_MAD join C), 'farthest' (C re-chosen by farthest-first "
                         "traversal of the visited states from the initial state, a d_t-cover whose centroids sit at the explored extremes; "
                         "options re-derived from the stored region changes) or 'off'.", choices=("add", "farthest", "off"))
    option_goal: str = option("centroid", "skill-smdp: where an option o_{c,c'} ends and what its reward (eq. 7.14) pays: 'region' (entering c''s region, "
                              "the thesis) or 'centroid' (reaching the centroid state c' itself; eq. 7.14 with the centroid for its region).",
                              choices=("region", "centroid"))
    option_bins: int = option(32, "skill-smdp: radial-basis features per coordinate of (s, c) at the option network's input (as --input-bins "
                              "for the workers); 0: the raw scaled coordinates (the earlier agent).", minimum=0)
    train_every: int = option(100, "skill-smdp: env steps between training rounds (--mad-updates steps of d_MAD, Refine C, --option-updates "
                              "steps of the options), each at the end of the episode in which they pass (1: after every episode, Alg. 7.1).", minimum=1)
    option_updates: int = option(50, "skill-smdp: DDQN steps of the option network per training round (batch --option-batch); the earlier "
                                 "agent took one step of --batch-size after every env step.", minimum=0)
    option_batch: int = option(128, "skill-smdp: hindsight-relabelled transitions per DDQN step of the option network.", minimum=1)
    intra_option: str = option("primitive", "skill-smdp: intra-option Q-learning (Sutton, Precup & Singh 1999) on each env step: 'primitive' "
                               "(the primitive action an option takes updates Q(s, a)) or 'all' (also every option whose policy takes that "
                               "action in s: Q(s, o) += alpha [r + gamma U(s', o) - Q(s, o)], U = Q(s', o), or max_b Q(s', b) where o ends).",
                               choices=("primitive", "all"))
    q_replay: int = option(50, "skill-smdp: minibatches of --option-batch stored transitions replayed per training round through the "
                           "one-step Q-learning update of their primitive action (and of the consistent options with --intra-option all), "
                           "so that the primitive values reach the shortest path's and beat the options that detour; not in the thesis "
                           "(FLAT replays nothing); 0: none (the earlier agent).", minimum=0)
    smdp_ties: str = option("visits", "skill-smdp: how epsilon-greedy over A u O breaks ties among equal values while learning (all values are 0 "
                            "before the first reward): 'visits' (toward the column whose target region, a primitive action's own region, has "
                            "seen the fewest env steps; count-based, not in the thesis, as --manager-ties of hrl; EmptyGridWorld found its goal "
                            "in 5 of 5 seeds instead of 4) or 'random' (the thesis, the earlier default); the final greedy policy breaks ties "
                            "at random either way.", choices=("visits", "random"))
    mad_updates: int = option(20, "skill-smdp: gradient steps of loss 7.11 on the growing dataset per training round (--train-every).", minimum=0)
    mad_batch: int = option(128, "skill-smdp: pairs per MAD gradient step.", minimum=1)
    mad_gamma: float = option(0.9, "skill-smdp: gamma of the gamma^d_TD weight of loss 7.11 (0.9 keeps it closer to the shortest d_TD).", minimum=0.0, below=1.0 + 1e-9)
    # sil (Oh et al. 2018; Tables 5.1, 6.2)
    sil_lr: float = option(7e-4, "sil: Adam learning rate (Table 5.1).", minimum=1e-12)
    sil_n_steps: int = option(6, "sil: A2C steps per iteration (Table 5.1).", minimum=1)
    sil_entropy: float = option(0.01, "sil: entropy regularisation alpha (Table 5.1).", minimum=0.0)
    sil_updates: int = option(4, "sil: SIL updates per iteration M (Table 5.1).", minimum=0)
    sil_batch: int = option(512, "sil: SIL batch size (Table 5.1).", minimum=1)
    sil_value_weight: float = option(0.01, "sil: SIL value-loss weight beta^sil (Table 5.1).", minimum=0.0)
    sil_buffer: int = option(10_000, "sil: SIL replay capacity (Table 5.1).", minimum=1)
    sil_backend: str = option("numpy", "sil / sil-exp / invariant-hrl workers (vector observations): 'numpy' (the A2C and SIL gradients by hand, "
                              "madrep.agents.numpy_ac; same losses and initial weights, ~4x faster) or 'torch' (autograd, the earlier path; images always).",
                              choices=("numpy", "torch"))
    # sil-exp / invariant-hrl (ch. 5, Table 5.1)
    count_beta: float = option(0.2, "sil-exp / invariant-hrl workers: beta of the count-based bonus beta/sqrt(N(s)) (Table 5.1).", minimum=0.0)
    cell: int = option(6, "invariant-hrl: d of the oracle compression f(x, y) = (floor(x/d), floor(y/d)) of the location obs[0:2] (Fig. 5.2); "
                       "the rest of the observation is the task state (6: the four rooms of KeyDoorTreasure, 2 x 2 regions).", minimum=1)
    option_limit: int = option(100, "invariant-hrl: time limit of one option in env steps (§5.1.3: 100; a time-out pays -0.1).", minimum=1)
    inv_eps: tuple[float, ...] = option((0.05, 0.005), "invariant-hrl: manager epsilon-greedy, linear from the first to the second value over --steps (Table 5.1).")
    inv_q_lr: float = option(0.5, "invariant-hrl: step size alpha of the manager's SMDP Q-learning (not in Table 5.1; 0.1 propagated the sparse "
                             "treasure too slowly at 30k steps).", minimum=1e-9)
    inv_ties: str = option("visits", "invariant-hrl: how the manager breaks ties among equal-valued options (all values are 0 before the first "
                           "treasure): 'visits' (toward the option whose target abstract state (z', s) / (z, s') / its own for exploration has seen "
                           "the fewest env steps; count-based, not in the thesis, as --manager-ties of hrl) or 'random' (the thesis' epsilon-greedy, "
                           "the earlier default).",
                           choices=("random", "visits"))
    inv_keep_visits: bool = option(False, "invariant-hrl --transfer: keep the manager's --inv-ties visit counts across tasks (the first "
                                   "version did; reset with the manager's values, KeyDoorTreasure1 -> 2 reached 2.7 sooner in 2 of 2 seeds).")
    inv_sil_returns: str = option("option", "invariant-hrl: returns of the workers' SIL replay: 'option' (of eq. 5.1 (+ rho) alone: a success "
                                  "is imitated for how soon it reached the target; the bonus still drives A2C; not in the thesis) or 'bonus' (of "
                                  "eq. 5.1 + beta/sqrt(N(s')), the A2C rewards; the earlier default, whose successes wandered ~4x the shortest path).",
                                  choices=("option", "bonus"))
    inv_manager_bonus: float = option(0.0, "invariant-hrl: beta_m of a count bonus beta_m/sqrt(N(x')) added to the manager's SMDP reward when an "
                                      "option ends alive in abstract state x' (N: option ends there so far; none on a terminal step), so novelty "
                                      "propagates to the frontier and options that kill or time out lose value (not in the thesis: its manager "
                                      "learns from the task reward alone; 0 = off).", minimum=0.0)
    inv_sil_updates: int = option(4, "invariant-hrl: SIL updates of a worker per sil_n_steps steps of its option, run when the option ends (Table 5.1: HRL M in [1, 4]).", minimum=0)
    controllability: bool = option(False, "invariant-hrl: add rho = G/K (eq. 5.2) to a region option's success reward, G the successes among the "
                                   "K options run after it (HRL-CO).")
    controllability_k: int = option(10, "invariant-hrl: horizon K of eq. 5.2 (the thesis: 10).", minimum=1)
    inv_rho_end: str = option("fail", "invariant-hrl --controllability: eq. 5.2 when the episode ends before K options followed a success: "
                              "'fail' (a lost life: the options that never ran count as failures, K stays fixed as in the thesis; a time "
                              "limit or the goal: K = the options that followed) or 'followed' (K = the options that followed in every "
                              "case, the earlier default, which gave a success followed by a fall through two regions to its death 2/3).",
                              choices=("fail", "followed"))
    transfer: str = option("", "invariant-hrl / sil-exp: worlds learned first, in order, --task-steps each (0: --steps), with the same --env-kwargs "
                           "(Fig. 5.6); then --env with regions and region options kept, manager and task options reset (invariant-hrl), "
                           "or with the replay cleared (sil-exp).")
