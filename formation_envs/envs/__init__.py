"""Environment views of the batched simulator (PettingZoo, Gymnasium, vector, SB3)."""

from .gym_env import FormationGymEnv
from .parallel import FormationParallelEnv, env, parallel_env, raw_env
from .vector import FormationVectorEnv

__all__ = [
    "FormationGymEnv",
    "FormationParallelEnv",
    "FormationVectorEnv",
    "env",
    "parallel_env",
    "raw_env",
]
