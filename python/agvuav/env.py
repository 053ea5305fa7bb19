"""The gymnasium classes over the Rust core (``agvuav._agvuav``).

Seeds follow the CLI: ``reset(seed=s)`` starts the stream ``s`` and episode ``k`` of it is
drawn from ``derive_seed(s, k)``, exactly as ``agvuav rollout --seed s`` draws its episodes,
so the same seed and actions give the same trajectory in Python and in the CLI.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from agvuav._agvuav import INFO_KEYS, RawEnv, RawVectorEnv, derive_seed

# The info entries that count things (ints) and the one flag; the rest are reward terms.
_INT_KEYS = {"steps", "new_collisions", "new_targets", "episode_step", "targets_collected", "collisions"}
_BOOL_KEYS = {"airborne"}
_DTYPES = {**{k: np.int64 for k in _INT_KEYS}, **{k: np.bool_ for k in _BOOL_KEYS}}


def _spaces(raw: RawEnv | RawVectorEnv) -> tuple[list[str], spaces.Box, spaces.Box]:
    names, low, high = raw.layout()
    observation = spaces.Box(np.array(low, np.float32), np.array(high, np.float32), dtype=np.float32)
    action = spaces.Box(-1.0, 1.0, shape=(len(raw.action_names),), dtype=np.float32)
    return names, observation, action


def _paths(demo_starts: str | list[str] | None) -> list[str] | None:
    if demo_starts is None:
        return None
    return [str(demo_starts)] if isinstance(demo_starts, (str, bytes)) or hasattr(demo_starts, "__fspath__") else [str(p) for p in demo_starts]


def _info(values: list[float]) -> dict[str, Any]:
    info: dict[str, Any] = {}
    for key, value in zip(INFO_KEYS, values):
        info[key] = int(value) if key in _INT_KEYS else bool(value) if key in _BOOL_KEYS else float(value)
    return info


class Env(gymnasium.Env):
    """One AGV–UAV coalition in a scene.

    Args:
        scene: a bundled scene name (``"small"``, ``"warehouse"``) or a path to a ``.ron`` file.
        decision_period: env steps each action is held for (ML-Agents' DecisionRequester);
            the reward is summed over them and ``info["steps"]`` says how many were taken.
        render_mode: ``None`` or ``"rgb_array"`` (a top-down picture drawn with NumPy; the 3D
            view needs the window build, ``agvuav replay``).
        demo_starts: demo files (``.ron``, recorded every step, e.g. ``demos/keyboard-small.ron``)
            whose states a ``demo_share`` of episodes starts from, as ``agvuav train``'s
            ``demo_starts`` does: the demo episode's layout, its actions replayed up to a
            state drawn by the episode's seed (``info["demo_start"]`` says which episodes
            did). ``set_demo_share(x)`` changes the share from the next reset (to fade it).
        shaping: the potential-based path shaping's reward per metre (0: off), ``F = γΦ(s′) −
            Φ(s)`` with ``Φ`` minus the path length to the nearest uncollected target (and
            the UAV's height error), added to the reward; ``info["shaping"]`` holds ``F``,
            ``info["episode_return"]`` stays the paper's reward. ``gamma`` is the learner's
            discount per decision; with it the optimal policies are unchanged.

    Observations are the scene's layout (``env.obs_names``, bounds per entry); actions are
    ``(agv_accel_x, agv_accel_y, uav_accel_z)`` in [-1, 1], and on a scene whose UAV flies
    free (``scenes/warehouse-free.ron``) ``uav_accel_x, uav_accel_y`` follow
    (``env.action_names``). ``info`` holds the reward terms,
    this step's collisions and pick-ups and the episode's totals (``agvuav.INFO_KEYS``).
    ``reset(options={"episode_seed": s})`` starts the episode drawn from ``s`` itself (the
    seeds ``agvuav eval`` prints).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        scene: str = "warehouse",
        decision_period: int = 1,
        render_mode: str | None = None,
        *,
        demo_starts: str | list[str] | None = None,
        demo_share: float = 0.5,
        shaping: float = 0.0,
        gamma: float = 0.99,
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self._raw = RawEnv(scene, int(decision_period), _paths(demo_starts), float(demo_share), float(shaping), float(gamma))
        self._shaping = float(shaping) != 0.0
        self.obs_names, self.observation_space, self.action_space = _spaces(self._raw)
        self.action_names = self._raw.action_names
        self.render_mode = render_mode
        self.scene_name = self._raw.scene_name
        self.scene_hash = self._raw.scene_hash
        self.decision_period = self._raw.decision_period
        self.max_episode_steps = self._raw.max_episode_steps
        self._stream: int | None = None
        self._episodes = 0
        self._plan = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"episode_seed"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; known: ['episode_seed']")
        if "episode_seed" in options:
            episode_seed = int(options["episode_seed"])
        else:
            if seed is not None:
                self._stream, self._episodes = int(seed), 0
            elif self._stream is None:
                self._stream, self._episodes = int(self.np_random.integers(0, 2**63)), 0
            episode_seed = derive_seed(self._stream, self._episodes)
            self._episodes += 1
        obs, demo_seed = self._raw.reset(episode_seed)
        info: dict[str, Any] = {"episode_seed": np.uint64(episode_seed)}
        if self._raw.demo_share is not None:
            info["demo_start"] = demo_seed is not None
            if demo_seed is not None:
                info["demo_episode_seed"] = np.uint64(demo_seed)
        return obs, info

    def set_demo_share(self, share: float) -> None:
        """From the next reset on, a ``share`` of episodes starts from the demo states."""
        self._raw.set_demo_share(float(share))

    def step(self, action):
        action = np.asarray(action, dtype=np.float32)
        if action.shape != self.action_space.shape:
            raise ValueError(f"the action must have shape {self.action_space.shape}, got {action.shape}")
        obs, reward, terminated, truncated, values, shaped = self._raw.step(np.ascontiguousarray(action))
        info = _info(values)
        if self._shaping:
            info["shaping"] = float(shaped)
        return obs, float(reward), terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._plan is None:
            self._plan = self._raw.floor_plan()
        return _top_down(self._plan, self._raw.state_values(), self._raw.targets())

    def state_values(self) -> list[float]:
        """The coalition's state in the order ``agvuav rollout`` hashes it (for tests)."""
        return self._raw.state_values()


def _top_down(plan, state, targets, px_per_m: float | None = None) -> np.ndarray:
    """A top-down RGB picture: floor, racks (darker when taller), targets (faded once
    collected), the AGV as a blue square and the UAV as a ring that grows with its lift."""
    (size_x, size_z), racks, agv_half, uav_half, max_lift, colors = plan
    scale = px_per_m or 480.0 / max(size_x, size_z)
    w, h = int(round(size_x * scale)), int(round(size_z * scale))
    img = np.full((h, w, 3), 215, np.uint8)
    cols = (np.arange(w) + 0.5) / scale - size_x / 2
    rows = (np.arange(h) + 0.5) / scale - size_z / 2
    x, z = np.meshgrid(cols, rows)
    tallest = max([r[4] for r in racks], default=1.0)
    for cx, cz, sx, sz, height in racks:
        inside = (np.abs(x - cx) <= sx / 2) & (np.abs(z - cz) <= sz / 2)
        img[inside] = np.array([150, 110, 70]) * (1.0 - 0.35 * height / tallest)
    for (tx, _ty, tz, radius, collected), rgb in zip(targets, colors):
        disc = (x - tx) ** 2 + (z - tz) ** 2 <= max(radius, 0.25) ** 2
        color = np.array(rgb) * 255
        img[disc] = color * 0.3 + 180 if collected else color
    ax, _ay, az = state[0:3]
    body = (np.abs(x - ax) <= agv_half[0]) & (np.abs(z - az) <= agv_half[2])
    img[body] = (40, 80, 200)
    lift = state[9]
    ring_r = uav_half[0] * (1.0 + 1.5 * lift / max(max_lift, 1e-6))
    ux, _uy, uz = state[6:9]
    d2 = (x - ux) ** 2 + (z - uz) ** 2
    img[(d2 <= ring_r**2) & (d2 >= (0.6 * ring_r) ** 2)] = (230, 60, 40)
    return img


class VectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` envs stepped in parallel in Rust (rayon, GIL released).

    ``autoreset_mode`` is gymnasium's: ``NEXT_STEP`` (default; the step after an episode's
    end ignores that env's action and returns its reset) or ``SAME_STEP`` (the ending step
    returns the reset observation; the last one is in ``info["final_obs"]``, its info in
    ``info["final_info"]``). ``DISABLED`` is not offered.

    With ``copy=False`` the arrays returned are the buffers Rust writes into, reused by the
    next call (no copy at all); ``copy=True`` (default, as gymnasium's) returns copies.
    ``reset(seed=s)`` gives env ``i`` the stream ``derive_seed(s, i)`` (as the trainer's
    vector env); ``reset(seed=[s0, s1, …])`` gives env ``i`` the stream ``s_i``, which is
    what a single ``Env`` reset with ``seed=s_i`` uses. ``demo_starts``, ``demo_share``,
    ``shaping`` and ``gamma`` as ``Env``'s: an env that reset from a demo state has
    ``info["demo_start"]`` True, and ``info["shaping"]`` holds each step's ``F``.
    """

    def __init__(
        self,
        scene: str = "warehouse",
        num_envs: int = 8,
        decision_period: int = 1,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        copy: bool = True,
        *,
        demo_starts: str | list[str] | None = None,
        demo_share: float = 0.5,
        shaping: float = 0.0,
        gamma: float = 0.99,
    ):
        mode = AutoresetMode(autoreset_mode) if not isinstance(autoreset_mode, AutoresetMode) else autoreset_mode
        if mode == AutoresetMode.DISABLED:
            raise ValueError("autoreset_mode DISABLED is not offered: use NEXT_STEP or SAME_STEP")
        raw_mode = "same_step" if mode == AutoresetMode.SAME_STEP else "next_step"
        self._raw = RawVectorEnv(
            scene, int(num_envs), int(decision_period), raw_mode, _paths(demo_starts), float(demo_share), float(shaping), float(gamma)
        )
        self._starts = self._raw.demo_share is not None
        self._shaping = float(shaping) != 0.0
        self.num_envs = self._raw.num_envs
        self.obs_names, self.single_observation_space, self.single_action_space = _spaces(self._raw)
        self.action_names = self._raw.action_names
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {"autoreset_mode": mode, "render_modes": []}
        self.render_mode = None
        self.autoreset_mode = mode
        self.copy = copy
        self.decision_period = self._raw.decision_period
        n, obs_len = self.num_envs, len(self.obs_names)
        self._buffers = {
            "obs": np.zeros((n, obs_len), np.float32),
            "rewards": np.zeros(n, np.float64),
            "terminated": np.zeros(n, np.bool_),
            "truncated": np.zeros(n, np.bool_),
            "info": np.zeros((n, len(INFO_KEYS)), np.float64),
            "final_obs": np.zeros((n, obs_len), np.float32),
            "reset_mask": np.zeros(n, np.bool_),
            "episode_seeds": np.zeros(n, np.uint64),
            "demo_start": np.zeros(n, np.bool_),
            "shaping": np.zeros(n, np.float64),
        }
        self._seeded = False

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        if options:
            raise ValueError(f"VectorEnv.reset takes no options, got {sorted(options)}")
        obs, seeds = self._buffers["obs"], self._buffers["episode_seeds"]
        if seed is None and not self._seeded:
            seed = int(np.random.SeedSequence().entropy % 2**63)
        if isinstance(seed, (list, tuple, np.ndarray)):
            from_demo = self._raw.reset(obs, seeds, seeds=[int(s) for s in seed])
        elif seed is not None:
            from_demo = self._raw.reset(obs, seeds, seed=int(seed))
        else:
            from_demo = self._raw.reset(obs, seeds)
        self._seeded = True
        everyone = np.ones(self.num_envs, np.bool_)
        info: dict[str, Any] = {"episode_seed": seeds.copy(), "_episode_seed": everyone}
        if self._starts:
            info["demo_start"], info["_demo_start"] = np.array(from_demo, np.bool_), everyone.copy()
        return self._out(obs), info

    def set_demo_share(self, share: float) -> None:
        """From the next episode on, a ``share`` of each env's episodes starts from the demo states."""
        self._raw.set_demo_share(float(share))

    def step(self, actions):
        actions = np.ascontiguousarray(actions, dtype=np.float32)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, got {actions.shape}")
        b = self._buffers
        self._raw.step(actions, b)
        reset = b["reset_mask"].copy()
        stepped = ~reset if self.autoreset_mode == AutoresetMode.NEXT_STEP else np.ones(self.num_envs, np.bool_)
        step_info = self._step_info(b["info"], stepped)
        if self._shaping and stepped.any():
            step_info["shaping"], step_info["_shaping"] = np.where(stepped, b["shaping"], 0.0), stepped.copy()
        info = step_info
        if reset.any():
            # An env that reset reports its reset's info, as gymnasium's SyncVectorEnv does.
            info = self._step_info(b["info"], ~reset)
            if self._shaping and (~reset).any():
                info["shaping"], info["_shaping"] = np.where(~reset, b["shaping"], 0.0), ~reset
            info["episode_seed"] = np.where(reset, b["episode_seeds"], 0).astype(np.uint64)
            info["_episode_seed"] = reset
            if self._starts:
                info["demo_start"], info["_demo_start"] = b["demo_start"] & reset, reset.copy()
            if self.autoreset_mode == AutoresetMode.SAME_STEP:
                final_obs = np.full(self.num_envs, None, dtype=object)
                for i in np.flatnonzero(reset):
                    final_obs[i] = b["final_obs"][i].copy()
                info["final_obs"], info["_final_obs"] = final_obs, reset.copy()
                info["final_info"] = self._step_info(b["info"], reset)
                info["_final_info"] = reset.copy()
        return self._out(b["obs"]), self._out(b["rewards"]), self._out(b["terminated"]), self._out(b["truncated"]), info

    def _out(self, array: np.ndarray) -> np.ndarray:
        return array.copy() if self.copy else array

    def _step_info(self, values: np.ndarray, mask: np.ndarray) -> dict[str, Any]:
        """``INFO_KEYS`` as gymnasium batches infos: a column per key (0 where ``mask`` is
        False) and its mask ``_key``; no key at all when no env has it."""
        info: dict[str, Any] = {}
        if not mask.any():
            return info
        # One copy of the block, then a view per float column and a cast per count or flag.
        columns = values.copy() if mask.all() else np.where(mask[:, None], values, 0.0)
        for j, key in enumerate(INFO_KEYS):
            column = columns[:, j]
            info[key] = column.astype(_DTYPES[key]) if key in _DTYPES else column
            info[f"_{key}"] = mask.copy()
        return info
