"""PyBullet scenes of human reaching beside a Franka Panda: Gymnasium ids and a PettingZoo env.

Importing the package registers every id in `ENV_IDS` (no physics client is created).
"""

from human_models.names import lazy_exports
from reach_envs.registration import ENV_IDS, ENV_LAYOUTS, register_envs

register_envs()


def parallel_env(scene: str = "handover", **kwargs):
    """The human + robot PettingZoo parallel env (`reach_envs.multiagent.ReachParallelEnv`)."""
    from reach_envs.multiagent import ReachParallelEnv

    return ReachParallelEnv(scene=scene, **kwargs)


def aec_env(scene: str = "handover", **kwargs):
    """The AEC version of `parallel_env` (PettingZoo's `parallel_to_aec`)."""
    from reach_envs.multiagent import aec_env as make

    return make(scene=scene, **kwargs)


__all__ = ["ENV_IDS", "ENV_LAYOUTS", "aec_env", "parallel_env", "register_envs"]

__version__: str  # human_models.__version__ (one for the four packages), on first use
__getattr__ = lazy_exports(__name__, {"__version__": "human_models"})
