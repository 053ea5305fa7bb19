"""load_demo and the Minari export, on demos the CLI's planner records here."""

import re

import numpy as np
import pytest

import agvuav


@pytest.fixture(scope="module")
def demos(run_cli, tmp_path_factory):
    """The same two planner episodes recorded whole and decisions-only."""
    folder = tmp_path_factory.mktemp("demos")
    full, decisions = folder / "full.ron", folder / "decisions.ron"
    common = ["expert", "--scene", "scenes/small.ron", "--episodes", "2", "--seed", "3", "--noise", "0.3"]
    run_cli(*common, "--out", str(full))
    run_cli(*common, "--decisions-only", "--out", str(decisions))
    return full, decisions


def test_load_demo_gives_arrays_and_the_header(demos):
    full, decisions = demos
    d = agvuav.load_demo(str(full))
    n = len(d["rewards"])
    assert d["obs"].shape == (n, len(d["obs_names"])) and d["obs"].dtype == np.float32
    assert d["actions"].shape == (n, 3) and d["labels"].shape == (n, 3)
    assert not np.array_equal(d["actions"], d["labels"]), "DART noise: executed differs from the label"
    assert d["episode_starts"].sum() == 2 and d["episode_starts"][0]
    assert d["dones"].sum() == 2 and d["dones"][-1]
    assert d["scene"] == "small" and d["decision_period"] == 5 and not d["decisions_only"]
    assert sorted(d["episode_seeds"]) == [0, 1]
    dec = agvuav.load_demo(str(decisions))
    assert dec["decisions_only"] and len(dec["rewards"]) < n / 4


def test_a_damaged_demo_raises_naming_file_and_line(demos, tmp_path):
    full, _ = demos
    lines = full.read_text().splitlines()
    lines[5] = lines[5].replace("obs:[", "obs:[nan,", 1)
    bad = tmp_path / "bad.ron"
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=r"bad\.ron:6"):
        agvuav.load_demo(str(bad))
    with pytest.raises(FileNotFoundError):
        agvuav.load_demo(str(tmp_path / "none.ron"))


def test_minari_export_replays_the_recording(demos, minari_root):
    """Minari needs the observation after each step; the export replays each episode. The
    whole demo's transitions are the recording's own; the decisions-only demo of the same
    episodes gives the same data at the decision steps, rewards summed over each period."""
    import minari

    full, decisions = demos
    d = agvuav.load_demo(str(full))
    agvuav.to_minari(full, "agvuav/small/full-v0")
    agvuav.to_minari(decisions, "agvuav/small/decisions-v0", actions="label")
    whole = minari.load_dataset("agvuav/small/full-v0")
    assert whole.total_episodes == 2 and whole.total_steps == len(d["rewards"])
    dec = minari.load_dataset("agvuav/small/decisions-v0")
    assert dec.total_episodes == 2
    for e, (a, b) in enumerate(zip(whole.iterate_episodes(), dec.iterate_episodes())):
        rows = np.flatnonzero(d["episode"] == e)
        # The file keeps 4 decimals of each observation; Minari gets the replay's exact ones.
        np.testing.assert_allclose(a.observations[:-1], d["obs"][rows], rtol=0, atol=5.1e-5)
        np.testing.assert_array_equal(a.actions, d["actions"][rows])
        np.testing.assert_allclose(a.rewards, d["rewards"][rows], atol=1e-6)
        assert a.terminations[-1] == d["terminated"][rows[-1]] and a.truncations[-1] == d["truncated"][rows[-1]]
        steps = d["step"][rows]
        at_decisions = np.flatnonzero(steps % 5 == 0)
        np.testing.assert_array_equal(b.observations[: len(at_decisions)], a.observations[at_decisions])
        np.testing.assert_array_equal(b.observations[-1], a.observations[-1])
        np.testing.assert_array_equal(b.actions[: len(at_decisions)], d["labels"][rows][at_decisions])
        assert b.rewards.sum() == pytest.approx(a.rewards.sum(), abs=1e-4)
        assert b.terminations[-1] == a.terminations[-1]


def test_minari_export_refuses_a_recording_the_simulation_does_not_replay(demos, tmp_path, minari_root):
    full, _ = demos
    lines = full.read_text().splitlines()
    # Another executed action at step 3 of episode 0: the replay departs at step 4.
    step = next(i for i, line in enumerate(lines) if "step:3," in line)
    lines[step] = re.sub(r"action:\([^)]*\)", "action:(-0.99,0.99,-0.99)", lines[step], count=1)
    doctored = tmp_path / "doctored.ron"
    doctored.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match="departs from the recording"):
        agvuav.to_minari(doctored, "agvuav/small/doctored-v0")
