"""Several coalitions on one floor as a PettingZoo ``ParallelEnv``: one agent per coalition,
all acting at once, the episode ending for all of them together (the team's targets are
shared). Seeds, actions and rewards are the CLI's, so ``agvuav rollout`` on the same scene
hashes the same trajectory.

    env = agvuav.parallel_env("warehouse-2x", decision_period=5)
    observations, infos = env.reset(seed=0)
    while env.agents:
        actions = {agent: env.action_space(agent).sample() for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)

PettingZoo is optional: ``pip install "./python[pettingzoo]"``.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv as _ParallelEnv

from agvuav._agvuav import INFO_KEYS, RawTeamEnv, derive_seed
from agvuav.env import _info


class ParallelEnv(_ParallelEnv):
    """Every coalition of ``scene`` as an agent ``coalition_<i>``.

    Args:
        scene: a bundled scene name (``"warehouse-2x"``: two coalitions on the paper's floor)
            or a path to a ``.ron`` file; a one-coalition scene gives one agent.
        decision_period: env steps each action is held for (the trainer's 5 by default).

    Each agent observes its coalition's layout (the others in its rays and as
    ``coalition/+k/dx|dz`` offsets) and acts with the scene's action entries. Rewards are
    per coalition (a shared target pays the coalition that collects it); contacts between
    coalitions are charged like racks. ``reset(seed=s)`` starts the episode stream ``s``
    (episode ``e`` drawn from ``derive_seed(s, e)``, as ``agvuav rollout --seed s``);
    ``infos[agent]`` holds ``agvuav.INFO_KEYS`` and ``episode_seed``.
    """

    metadata = {"name": "agvuav_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(self, scene: str = "warehouse-2x", decision_period: int = 5):
        self._raw = RawTeamEnv(scene, int(decision_period))
        names, low, high = self._raw.layout()
        self.obs_names = names
        self.action_names = self._raw.action_names
        self._observation_space = spaces.Box(np.array(low, np.float32), np.array(high, np.float32), dtype=np.float32)
        self._action_space = spaces.Box(-1.0, 1.0, shape=(len(self.action_names),), dtype=np.float32)
        self.possible_agents = [f"coalition_{i}" for i in range(self._raw.num_agents)]
        self.agents: list[str] = []
        self.scene_name = self._raw.scene_name
        self.decision_period = self._raw.decision_period
        self.max_episode_steps = self._raw.max_episode_steps
        self.render_mode = None
        self._stream: int | None = None
        self._episodes = 0
        self._np_random: np.random.Generator | None = None

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return self._observation_space

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return self._action_space

    def _check_agent(self, agent: str) -> None:
        if agent not in self.possible_agents:
            raise KeyError(f"no agent {agent!r}: this scene's agents are {self.possible_agents}")

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            if seed < 0:
                raise ValueError(f"seed must be zero or positive, got {seed}")
            self._stream, self._episodes = int(seed), 0
        elif self._stream is None:
            self._np_random, _ = seeding.np_random(None)
            self._stream, self._episodes = int(self._np_random.integers(0, 2**63)), 0
        episode_seed = derive_seed(self._stream, self._episodes)
        self._episodes += 1
        rows = self._raw.reset(episode_seed)
        self.agents = list(self.possible_agents)
        observations = {agent: rows[i] for i, agent in enumerate(self.agents)}
        infos = {agent: {"episode_seed": np.uint64(episode_seed)} for agent in self.agents}
        return observations, infos

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("no episode under way: call reset() first (and again after an episode ends)")
        unknown = set(actions) - set(self.agents)
        if unknown:
            raise KeyError(f"actions for {sorted(unknown)}, which are not acting now: {self.agents}")
        # A live agent without an action stands still (PettingZoo lets a caller leave one out).
        team = np.zeros((len(self.possible_agents), len(self.action_names)), np.float32)
        for i, agent in enumerate(self.possible_agents):
            if agent in actions:
                action = np.asarray(actions[agent], dtype=np.float32)
                if action.shape != self._action_space.shape:
                    raise ValueError(f"{agent}'s action must have shape {self._action_space.shape}, got {action.shape}")
                team[i] = action
        rows, rewards, terminated, truncated, values = self._raw.step(team)
        agents = self.agents
        observations = {agent: rows[i] for i, agent in enumerate(agents)}
        reward = {agent: float(rewards[i]) for i, agent in enumerate(agents)}
        terminations = dict.fromkeys(agents, bool(terminated))
        truncations = dict.fromkeys(agents, bool(truncated))
        infos = {agent: _info(list(values[i])) for i, agent in enumerate(agents)}
        if terminated or truncated:
            self.agents = []
        return observations, reward, terminations, truncations, infos

    def state_values(self) -> list[float]:
        """Every coalition's state in the order ``agvuav rollout`` hashes it."""
        return self._raw.state_values()

    def close(self) -> None:
        pass


def parallel_env(scene: str = "warehouse-2x", decision_period: int = 5) -> ParallelEnv:
    """A :class:`ParallelEnv`, made as PettingZoo's own environments are
    (``module.parallel_env(...)``)."""
    return ParallelEnv(scene, decision_period)


__all__ = ["INFO_KEYS", "ParallelEnv", "parallel_env"]
