"""Online agents (DDQN + PER, DDPG), replay memories and the learning loop."""
from madrep.agents.ddpg import DDPGAgent, DDPGConfig
from madrep.agents.ddqn import DDQNAgent, DDQNConfig
from madrep.agents.loop import learn_episodes, make_buffer
from madrep.agents.replay import PrioritizedReplayBuffer, ReplayBuffer, SumTree

__all__ = ["DDPGAgent", "DDPGConfig", "DDQNAgent", "DDQNConfig", "PrioritizedReplayBuffer", "ReplayBuffer",
           "SumTree", "learn_episodes", "make_buffer"]
