"""agvuav.VectorEnv against gymnasium's own SyncVectorEnv over agvuav.Env (the reference
implementation of gymnasium's autoreset modes), step for step, and its bad input."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import agvuav

N, PERIOD, SEED = 3, 5, 21


def reference(mode):
    seeds = [agvuav.derive_seed(SEED, i) for i in range(N)]
    sync = SyncVectorEnv(
        [lambda: agvuav.Env("small", decision_period=PERIOD) for _ in range(N)],
        autoreset_mode=mode,
    )
    return sync, seeds


def assert_same_info(ours, theirs, t):
    """The same keys with the same masks, and the same values where the mask is set."""
    assert sorted(ours) == sorted(theirs), f"info keys at step {t}"
    for key in theirs:
        if key.startswith("_") or not isinstance(theirs[key], np.ndarray) or theirs[key].dtype == object:
            continue
        mask = theirs[f"_{key}"]
        np.testing.assert_array_equal(ours[f"_{key}"], mask, err_msg=f"info['_{key}'] at step {t}")
        np.testing.assert_allclose(ours[key][mask], theirs[key][mask], atol=1e-6, err_msg=f"info[{key!r}] at step {t}")


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_matches_gymnasiums_sync_vector_env_across_episode_ends(mode):
    ours = agvuav.VectorEnv("small", num_envs=N, decision_period=PERIOD, autoreset_mode=mode)
    sync, seeds = reference(mode)
    assert ours.observation_space == sync.observation_space
    assert ours.action_space == sync.action_space
    assert ours.metadata["autoreset_mode"] == mode
    a, _ = ours.reset(seed=SEED)
    b, _ = sync.reset(seed=seeds)
    np.testing.assert_array_equal(a, b)
    rng = np.random.default_rng(0)
    ends = 0
    # The small scene's episodes are 1,000 steps, 200 decisions: 450 decisions cross two ends.
    for t in range(450):
        actions = rng.uniform(-1, 1, size=(N, 3)).astype(np.float32)
        oa, ra, ta, ua, ia = ours.step(actions)
        ob, rb, tb, ub, ib = sync.step(actions)
        np.testing.assert_array_equal(oa, ob, err_msg=f"observations at step {t}")
        np.testing.assert_allclose(ra, rb, rtol=0, atol=1e-6, err_msg=f"rewards at step {t}")
        np.testing.assert_array_equal(ta, tb)
        np.testing.assert_array_equal(ua, ub)
        assert_same_info(ia, ib, t)
        if mode == AutoresetMode.SAME_STEP:
            assert ("final_obs" in ia) == ("final_obs" in ib)
            if "final_obs" in ib:
                np.testing.assert_array_equal(ia["_final_obs"], ib["_final_obs"])
                for i in np.flatnonzero(ib["_final_obs"]):
                    np.testing.assert_array_equal(ia["final_obs"][i], ib["final_obs"][i])
                assert_same_info(ia["final_info"], ib["final_info"], t)
        ends += int(np.sum(ta | ua))
    assert ends >= 2 * N


def test_copy_false_hands_out_the_buffers_rust_writes():
    env = agvuav.VectorEnv("small", num_envs=2, decision_period=PERIOD, copy=False)
    obs, _ = env.reset(seed=0)
    first = obs.copy()
    obs2, rewards, *_ = env.step(np.zeros((2, 3), np.float32))
    assert obs2 is obs, "no copy: the same array, rewritten in place"
    copied = agvuav.VectorEnv("small", num_envs=2, decision_period=PERIOD)
    o1, _ = copied.reset(seed=0)
    o2, *_ = copied.step(np.zeros((2, 3), np.float32))
    assert o1 is not o2
    np.testing.assert_array_equal(o1, first)


def test_seed_streams_are_the_trainers():
    env = agvuav.VectorEnv("small", num_envs=2)
    obs, _ = env.reset(seed=5)
    single = agvuav.Env("small")
    for i in range(2):
        o, _ = single.reset(seed=agvuav.derive_seed(5, i))
        np.testing.assert_array_equal(obs[i], o)
    again, _ = env.reset(seed=5)
    np.testing.assert_array_equal(obs, again)
    nxt, _ = env.reset()
    assert not np.array_equal(obs, nxt), "an unseeded reset goes on with each env's stream"


def test_a_free_flying_uav_takes_five_entries_and_matches_sync_vector_env():
    ours = agvuav.VectorEnv("warehouse-free", num_envs=N, decision_period=PERIOD)
    sync = SyncVectorEnv([lambda: agvuav.Env("warehouse-free", decision_period=PERIOD) for _ in range(N)])
    assert ours.action_space == sync.action_space and ours.single_action_space.shape == (5,)
    a, _ = ours.reset(seed=SEED)
    b, _ = sync.reset(seed=[agvuav.derive_seed(SEED, i) for i in range(N)])
    np.testing.assert_array_equal(a, b)
    rng = np.random.default_rng(1)
    for t in range(60):
        actions = rng.uniform(-1, 1, size=(N, 5)).astype(np.float32)
        oa, ra, *_ = ours.step(actions)
        ob, rb, *_ = sync.step(actions)
        np.testing.assert_array_equal(oa, ob, err_msg=f"observations at step {t}")
        np.testing.assert_allclose(ra, rb, rtol=0, atol=1e-6, err_msg=f"rewards at step {t}")
    with pytest.raises(ValueError, match=r"shape \(3, 5\)"):
        ours.step(np.zeros((N, 3), np.float32))


def test_bad_arguments_raise_clear_python_exceptions():
    with pytest.raises(ValueError, match="num_envs"):
        agvuav.VectorEnv("small", num_envs=0)
    with pytest.raises(FileNotFoundError):
        agvuav.VectorEnv("nowhere.ron", num_envs=2)
    with pytest.raises(ValueError, match="DISABLED"):
        agvuav.VectorEnv("small", num_envs=2, autoreset_mode=AutoresetMode.DISABLED)
    env = agvuav.VectorEnv("small", num_envs=2)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((2, 3), np.float32))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((3, 3), np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(6, np.float32))
    with pytest.raises(ValueError, match="action 1 holds NaN"):
        env.step(np.array([[0, 0, 0], [0, np.nan, 0]], np.float32))
    with pytest.raises(ValueError, match="one seed per env"):
        env.reset(seed=[1, 2, 3])
    obs, *_ = env.step(np.zeros((2, 3), np.float32))
    assert np.isfinite(obs).all()
    assert isinstance(gym.make_vec("agvuav/Small-v0", num_envs=2, vectorization_mode="vector_entry_point").unwrapped, agvuav.VectorEnv)
