"""eyesim: a Soft Actor-Critic learns open-loop saccades of a 3-motor biomimetic eye (MuJoCo).

Importing the package registers the Gymnasium environment ``eyesim/Saccade-v0`` (single
env and a batched ``vector_entry_point``).
"""

import gymnasium as _gym

__version__ = "0.1.0"

ENV_ID = "eyesim/Saccade-v0"

if ENV_ID not in _gym.registry:
    _gym.register(
        id=ENV_ID,
        entry_point="eyesim.env:SaccadeEnv",
        vector_entry_point="eyesim.env:SaccadeVectorEnv",
        disable_env_checker=True,
    )
