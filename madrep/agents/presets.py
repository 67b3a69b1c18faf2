"""Agent configs per task: the defaults of :class:`DDQNConfig` / :class:`DDPGConfig`, tuned presets
for tasks where they do not learn in a dataset's budget, and user overrides on top; and the thesis'
settings of the ``train-agent`` agents (:func:`thesis_preset`, ``--preset thesis``).

MountainCar's reward is −1 until the flag, so ε-greedy DDQN with the generic defaults never leaves
the valley (all of 400 episodes at −200, measured). Its preset follows rl-baselines3-zoo's tuned
DQN (lr 4e-3, batch 128, 10 k buffer, γ 0.98, 8 updates every 16 steps, 256×256, ε to 0.07 over
24 k steps, target copy every 600 steps = 300 updates, uniform replay): episodes average about −170
after 300 episodes and −155 after 500 (seed 0).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Optional

from madrep.config import option
from madrep.errors import BadInput

PRESETS: dict[tuple[str, str], dict[str, Any]] = {
    ("ddqn", "MountainCar-v0"): {
        "lr": 4e-3, "batch_size": 128, "buffer_size": 10_000, "learning_starts": 1000, "gamma": 0.98,
        "train_freq": 16, "gradient_steps": 8, "target_update_interval": 300, "hidden": (256, 256),
        "eps_end": 0.07, "eps_decay_steps": 24_000, "per": False,
    },
}


def preset(policy: str, env_id: str) -> dict[str, Any]:
    """The tuned config fields for ``policy`` on ``env_id`` (goal-task ids and ``madrep/`` prefixes
    map to the gymnasium task), ``{}`` where the defaults apply."""
    from madrep.envs.goal_tasks import BASE_TASKS

    name = env_id.split("/", 1)[-1]
    return dict(PRESETS.get((policy, BASE_TASKS.get(name, name)), {}))


@dataclass
class AgentOptions:
    """Command-line overrides of the DDQN / DDPG configs (None: the default, or the env's preset)."""

    lr: Optional[float] = option(None, "Learning rate (DDQN: 1e-3; DDPG: actor and critic, 1e-3).", minimum=1e-12)
    gamma: Optional[float] = option(None, "Discount factor (default 0.99).", minimum=0.0, below=1.0 + 1e-9)
    batch_size: Optional[int] = option(None, "Replay batch size (DDQN 64, DDPG 128).", minimum=1)
    buffer_size: Optional[int] = option(None, "Replay capacity in transitions (DDQN 50000, DDPG 100000).", minimum=1)
    learning_starts: Optional[int] = option(None, "Env steps before the first update (DDQN 500, DDPG 1000 uniform-random steps).", minimum=0)
    hidden: Optional[str] = option(None, "Hidden layer sizes, comma separated (default 128,128; DDPG: actor and critic).")
    tau: Optional[float] = option(None, "Target network rate: DDQN 1.0 = hard copy every 250 updates, < 1 Polyak; DDPG Polyak 0.005.", minimum=1e-12, below=1.0 + 1e-9)
    eps_decay_steps: Optional[int] = option(None, "DDQN: steps over which epsilon decays linearly from 1.0 to 0.05 (default 5000).", minimum=1)
    per: Optional[bool] = option(None, "DDQN: prioritized experience replay (default on) or uniform replay.", flag="--per/--no-per")
    noise: Optional[str] = option(None, "DDPG exploration noise: gaussian (default) or ou (Ornstein-Uhlenbeck).")
    noise_sigma: Optional[float] = option(None, "DDPG noise scale as a fraction of the action half-range (default 0.1).", minimum=0.0)


def agent_config(policy: str, overrides: dict[str, Any] | None = None, env_id: str | None = None):
    """The DDQN / DDPG config: defaults, then the env's :data:`PRESETS`, then ``overrides``;
    ``lr`` and ``hidden`` set both DDPG nets."""
    from madrep.agents import DDPGConfig, DDQNConfig

    cls = DDQNConfig if policy == "ddqn" else DDPGConfig
    fields = {f.name: f for f in dataclasses.fields(cls)}
    values: dict[str, Any] = preset(policy, env_id) if env_id else {}
    for key, value in (overrides or {}).items():
        if value is None:
            continue
        targets = [f"actor_{key}", f"critic_{key}"] if policy == "ddpg" and key in ("lr", "hidden") else [key]
        for name in targets:
            if name not in fields:
                raise BadInput(f"agent option {key!r} does not exist for {policy} (known: {', '.join(fields)})")
            values[name] = _coerce(key, value, fields[name].default)
    if values.get("noise", "gaussian") not in ("gaussian", "ou"):
        raise BadInput(f"--noise: must be 'gaussian' or 'ou', got {values['noise']!r}")
    return cls(**values)


def _coerce(key: str, value: Any, default: Any) -> Any:
    """``value`` as the type of the config field's ``default``; BadInput naming ``key`` otherwise."""
    try:
        if isinstance(default, tuple):
            out = tuple(int(v) for v in ([v for v in value.split(",") if v.strip()] if isinstance(value, str) else value))
            if not out or min(out) < 1:
                raise ValueError
            return out
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise ValueError
            return value
        if isinstance(default, int):
            if isinstance(value, float) and not value.is_integer():
                raise ValueError
            out = int(value)
        elif isinstance(default, float):
            out = float(value)
        else:
            return str(value)
    except (TypeError, ValueError):
        raise BadInput(f"agent option {key!r}: bad value {value!r} (expected like {default!r})") from None
    if not math.isfinite(out) or out < 0 or (key in ("lr", "actor_lr", "critic_lr", "batch_size", "buffer_size", "train_freq") and out <= 0):
        raise BadInput(f"agent option {key!r}: must be positive, got {value!r}")
    return out


# --------------------------------------------------------------------------- train-agent --preset thesis
# The thesis' tables as AgentConfig fields (tests/test_agent_options.py holds them against the rows).
TABLE_6_1_WORKER = {  # Table 6.1, "Worker Hyperparameters" (the CNN's fully connected layers FC1(32), FC2(32))
    "hidden": (32, 32), "lr": 1e-3, "worker_eps_decay": 0.9998, "batch_size": 100, "tau": 0.05, "gamma": 0.95,
    "buffer_size": 500_000, "per_alpha": 0.6, "per_beta": 0.1,
}
TABLE_6_1_MANAGER = {"manager_eps_decay": 0.995, "manager_gamma": 0.95}  # Table 6.1, "Manager Hyperparameters"
TABLE_6_2_SIL = {"hidden": (32, 32), "gamma": 0.95, "per_alpha": 0.6, "per_beta": 0.1}  # Table 6.2, "SIL Hyperparameters"
TABLE_5_1 = {  # Table 5.1 (SIL, SIL-EXP and HRL-SIL of ch. 5); "HRL: [1, 4]" SIL updates: the upper end
    "hidden": (64, 64), "sil_lr": 7e-4, "sil_n_steps": 6, "sil_entropy": 0.01, "sil_updates": 4, "inv_sil_updates": 4,
    "sil_batch": 512, "sil_value_weight": 0.01, "sil_buffer": 10_000, "per_alpha": 0.6, "per_beta": 0.4,
    "inv_eps": (0.05, 0.005), "count_beta": 0.2,
}
SECTION_7_4 = {"eps_decay": 0.9995}  # §7.4: "epsilon_decay = 0.9995 updated at each step"
# the thesis' algorithm where madrep's default adds to it (each option's help says "not in the thesis" or "the thesis")
THESIS_ALGORITHM = {
    "input_bins": 0, "option_bins": 0,  # raw observations at the networks' input
    "manager_ties": "random", "smdp_ties": "random",  # epsilon-greedy, random ties
    "option_goal": "region", "q_replay": 0, "threshold_unit": "learned", "train_every": 1,  # Algorithm 7.1, eq. 7.14
    "inv_sil_returns": "bonus",  # SIL on the rewards the workers get (eq. 5.1 + the count bonus)
}
THESIS_TABLES: dict[str, tuple[dict[str, Any], ...]] = {
    "q": (SECTION_7_4,),
    "skill-smdp": (SECTION_7_4, THESIS_ALGORITHM),
    "hrl": (TABLE_6_1_WORKER, TABLE_6_1_MANAGER, THESIS_ALGORITHM),
    "hrl-transfer": (TABLE_6_1_WORKER, TABLE_6_1_MANAGER, THESIS_ALGORITHM),
    "ddqn-per": (TABLE_6_1_WORKER, THESIS_ALGORITHM),  # Table 6.2: "DQN-PER Hyperparameters: Same as Worker"
    "sil": (TABLE_5_1, THESIS_ALGORITHM),
    "sil-exp": (TABLE_5_1, THESIS_ALGORITHM),
    "invariant-hrl": (TABLE_5_1, THESIS_ALGORITHM),
}
CHAPTER_6_WORLDS = ("NineRooms", "KeyDoor0", "KeyDoor-v0")  # where sil is ch. 6's baseline (Table 6.2)


def thesis_preset(agent: str, env_id: str = "") -> dict[str, Any]:
    """The thesis' settings of ``agent`` as AgentConfig fields: its tables' rows, filtered to the fields the
    agent reads. sil on a chapter-6 world (NineRooms, KeyDoor) takes Table 6.2 on top of Table 5.1, whose
    values are the SIL paper's that Table 6.2 refers to ("Same as reported in Self Imitation Learning paper")."""
    from madrep.agents.configs import applies

    tables = THESIS_TABLES[agent]
    if agent == "sil" and env_id.split("/", 1)[-1].startswith(CHAPTER_6_WORLDS):
        tables = (*tables, TABLE_6_2_SIL)
    out: dict[str, Any] = {}
    for table in tables:
        out.update({k: v for k, v in table.items() if applies(k, agent)})
    return out


def preset_config(name: str, env_id: str = "", **fields: Any):
    """An AgentConfig from preset ``name`` (none | thesis) for ``fields["agent"]`` on ``env_id``, then ``fields``
    on top; ``preset`` records the name. The CLI passes the options given on the command line as ``fields``."""
    from madrep.agents.configs import PRESETS, AgentConfig

    if name not in PRESETS:
        raise BadInput(f"--preset: unknown {name!r} (choose from {', '.join(PRESETS)})")
    agent = fields.get("agent", AgentConfig.agent)
    base = thesis_preset(agent, env_id) if name == "thesis" else {}
    return AgentConfig(**{**base, **fields, "preset": name})
