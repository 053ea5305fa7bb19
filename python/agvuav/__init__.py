"""agvuav from Python: the AGV–UAV warehouse simulator as gymnasium environments.

- ``agvuav.Env(scene="warehouse", decision_period=1)``: one environment (``gymnasium.Env``).
- ``agvuav.VectorEnv(scene, num_envs)``: envs stepped in parallel in Rust
  (``gymnasium.vector.VectorEnv``).
- ``agvuav.parallel_env(scene="warehouse-2x", decision_period=5)``: every coalition of a
  scene as an agent of a PettingZoo ``ParallelEnv`` (needs ``pettingzoo``).
- ``agvuav.load_demo(path)``: a recorded demo as NumPy arrays; ``agvuav.to_minari`` writes
  one as a Farama Minari dataset.

Registered ids: ``agvuav/Small-v0``, ``agvuav/Warehouse-v0``, ``agvuav/WarehouseFree-v0``
(the paper's floor with a UAV that flies free: five action entries) and
``agvuav/WarehouseShelves-v0`` (the same with cargo on rack tops), ``agvuav/WarehouseWall-v0``
(a hall where a wall makes flight pay); decision period 1, as
the simulation steps; pass ``decision_period=5`` to ``gymnasium.make`` for the trainer's).
"""

from agvuav._agvuav import ACTION_NAMES, INFO_KEYS, bundled_scenes, derive_seed, load_demo
from agvuav.env import Env, VectorEnv
from agvuav.minari_export import to_minari

__all__ = [
    "ACTION_NAMES",
    "INFO_KEYS",
    "Env",
    "VectorEnv",
    "bundled_scenes",
    "derive_seed",
    "load_demo",
    "parallel_env",
    "to_minari",
]


def parallel_env(scene: str = "warehouse-2x", decision_period: int = 5):
    """Every coalition of ``scene`` as an agent of a PettingZoo ``ParallelEnv``
    (:class:`agvuav.parallel.ParallelEnv`); PettingZoo is imported here, not by ``import agvuav``."""
    from agvuav.parallel import parallel_env as make

    return make(scene, decision_period)


def _register() -> None:
    import gymnasium

    for env_id, scene in [
        ("agvuav/Small-v0", "small"),
        ("agvuav/Warehouse-v0", "warehouse"),
        ("agvuav/WarehouseFree-v0", "warehouse-free"),
        ("agvuav/WarehouseShelves-v0", "warehouse-shelves"),
        ("agvuav/WarehouseWall-v0", "warehouse-wall"),
    ]:
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="agvuav.env:Env",
                vector_entry_point="agvuav.env:VectorEnv",
                kwargs={"scene": scene},
            )


_register()
