"""Demo files as Farama Minari datasets, for ``imitation``, d3rlpy and Minari users.

A demo stores, per recorded step, the observation the action was chosen on, not the one
that followed, and a decisions-only demo (``agvuav expert --decisions-only``) stores only
every ``decision_period``-th step. Minari wants ``N + 1`` observations and the reward of each
transition. So each episode is *replayed* in the simulation from its seed, with every
recorded action held until the next recorded step, as ``agvuav replay`` does. The replay's
observations are checked against the recorded ones (which the file rounds to 4 decimals;
Minari gets the replay's exact values). If they differ, the demo came from
another build of the simulation, and the export stops rather than write data that never
happened. Each Minari step is one recorded step: its action, the reward summed until the
next recorded step, and the observation there.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from agvuav._agvuav import bundled_scenes, load_demo


def to_minari(
    demo_path: str | Path,
    dataset_id: str,
    *,
    scene: str | None = None,
    actions: str = "executed",
    author: str | None = None,
    description: str | None = None,
    data_format: str = "hdf5",
    tolerance: float = 1e-4,
):
    """Writes the demo at ``demo_path`` as the Minari dataset ``dataset_id``; returns it.

    Args:
        scene: the scene the demo was recorded on; default: the bundled scene of the demo's
            scene name (its content hash must match the demo's).
        actions: ``"executed"`` (what the simulation ran) or ``"label"`` (what the driver
            chose, which differs in DART demos: ``expert --noise``); replay always runs the
            executed ones.
        tolerance: largest difference between a replayed and a recorded observation entry
            (demo files keep 4 decimals, so a faithful replay differs by up to 5e-5).
    """
    import gymnasium
    import minari
    from minari.data_collector import EpisodeBuffer

    from agvuav.env import Env

    if actions not in ("executed", "label"):
        raise ValueError(f"actions must be 'executed' or 'label', got {actions!r}")
    demo = load_demo(str(demo_path))
    if scene is None:
        if demo["scene"] not in bundled_scenes():
            raise ValueError(f"the demo is of scene {demo['scene']!r}, which is not bundled: pass scene=<path>")
        scene = demo["scene"]
    env = Env(scene=scene, decision_period=1)
    if env.scene_hash != demo["scene_hash"]:
        raise ValueError(
            f"{demo_path} was recorded on another version of scene {demo['scene']!r} "
            f"(hash {demo['scene_hash']}, this one {env.scene_hash}): pass scene=<the file it was recorded on>"
        )
    if list(env.obs_names) != list(demo["obs_names"]):
        raise ValueError(f"{demo_path}'s observation layout differs from scene {scene!r}'s")
    chosen = demo["actions"] if actions == "executed" else demo["labels"]
    buffers = []
    episodes = demo["episode"]
    for index in np.unique(episodes):
        rows = np.flatnonzero(episodes == index)
        buffers.append(_replay_episode(env, demo, rows, chosen, int(index), demo_path, tolerance, EpisodeBuffer))
    about = (
        f"agvuav demo {Path(demo_path).name}: scene {demo['scene']}, source {demo['source']}, "
        f"decision period {demo['decision_period']}, recorded {demo['date']}, {actions} actions"
    )
    # A bundled scene's registered id lets `dataset.recover_environment()` rebuild the env.
    registered = {"small": "agvuav/Small-v0", "warehouse": "agvuav/Warehouse-v0"}.get(scene)
    return minari.create_dataset_from_buffers(
        dataset_id=dataset_id,
        buffer=buffers,
        env=gymnasium.make(registered).spec if registered else None,
        observation_space=env.observation_space,
        action_space=env.action_space,
        algorithm_name=str(demo["source"]),
        author=author,
        description=description or about,
        data_format=data_format,
    )


def _replay_episode(env, demo, rows, chosen, index, demo_path, tolerance, EpisodeBuffer):
    """One episode's Minari buffer, replayed from its seed (see the module's doc)."""
    seed = demo["episode_seeds"][index]
    obs, _ = env.reset(options={"episode_seed": seed})
    steps = demo["step"][rows]
    if steps[0] != 0:
        raise ValueError(f"{demo_path}: episode {index} does not start at step 0")
    observations, rewards = [], []
    terminated = truncated = False
    for k, row in enumerate(rows):
        recorded = demo["obs"][row]
        diff = float(np.max(np.abs(obs - recorded)))
        if not diff <= tolerance:
            raise ValueError(
                f"{demo_path}: replaying episode {index} departs from the recording at step {steps[k]} "
                f"(largest observation difference {diff:.3g} > {tolerance}): the demo was recorded "
                "with another build of the simulation; record it again with this one"
            )
        observations.append(obs)
        hold = 1 if k + 1 == len(rows) else int(steps[k + 1] - steps[k])
        reward = 0.0
        for _ in range(hold):
            obs, r, terminated, truncated, _info = env.step(demo["actions"][row])
            reward += r
            if (terminated or truncated) and k + 1 < len(rows):
                raise ValueError(f"{demo_path}: replaying episode {index} ends before its recording does")
        rewards.append(reward)
    observations.append(obs)
    # The recording's own ends: `expert --max-episode-steps` cuts an episode the scene would go on with.
    last = rows[-1]
    terminated = bool(demo["terminated"][last]) or terminated
    truncated = bool(demo["truncated"][last]) or (truncated and not terminated)
    n = len(rows)
    return EpisodeBuffer(
        id=index,
        seed=int(seed),
        observations=np.asarray(observations, np.float32),
        actions=np.asarray(chosen[rows], np.float32),
        rewards=np.asarray(rewards, np.float64),
        terminations=np.array([False] * (n - 1) + [terminated]),
        truncations=np.array([False] * (n - 1) + [truncated and not terminated]),
    )
