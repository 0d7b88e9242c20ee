"""Demonstrations (docs/design.md §5): the file format, recording, and the `demonstrations`
commands."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from htspg.cli import build_parser, main
from htspg.demos import DEFAULT_PATH, Demonstrations, describe, record
from htspg.errors import HtspgError


def _synthetic() -> Demonstrations:
    rng = np.random.default_rng(0)
    n = 7
    return Demonstrations(
        obs=rng.normal(size=(n, 11)),
        action=rng.uniform(-1, 1, size=(n, 3)),
        reward=np.array([0, 0, 1, 1, 0, 0, 1.0]),
        dense_reward=np.arange(n, dtype=np.float64),
        x_position=np.linspace(0, 3, n),
        episode_length=np.array([4, 3]),
        provenance={"command": "htspg demonstrations make --seed 0", "seed": 0},
    )


def test_per_episode_returns() -> None:
    """Dense and sparse returns sum each episode's steps."""
    demos = _synthetic()
    np.testing.assert_array_equal(demos.dense_return, [0 + 1 + 2 + 3, 4 + 5 + 6])
    np.testing.assert_array_equal(demos.sparse_return, [2, 1])
    assert demos.summary()["mean_dense_return"] == 10.5


def test_save_and_load_round_trip(tmp_path: Path) -> None:
    """Arrays and provenance survive the .npz; the .json beside it holds the provenance."""
    demos = _synthetic()
    npz, side = demos.save(tmp_path / "d.npz")
    loaded = Demonstrations.load(npz)
    for name in ("obs", "action", "reward", "dense_reward", "x_position", "episode_length"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(demos, name))
    assert loaded.provenance == demos.provenance == json.loads(side.read_text())


def test_missing_or_foreign_file_is_an_htspg_error(tmp_path: Path) -> None:
    """A missing file names the command that makes one; a foreign .npz is refused."""
    with pytest.raises(HtspgError, match="htspg demonstrations make"):
        Demonstrations.load(tmp_path / "none.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(2))
    with pytest.raises(HtspgError, match="not a demonstrations file"):
        Demonstrations.load(tmp_path / "other.npz")


class _StandStill:
    """A stand-in demonstrator: always the zero action."""

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        assert deterministic
        return np.zeros(3, dtype=np.float32), None


def test_record_keeps_every_step_of_each_episode() -> None:
    """Recorded episodes replay exactly on the env: same observations and dense rewards."""
    demos = record(_StandStill(), episodes=2, seed=5)
    assert demos.episodes == 2 and demos.obs.shape == (demos.episode_length.sum(), 11)
    env = gym.make("htspg/SparseHopper-v0")
    start = 0
    for k, length in enumerate(demos.episode_length):
        obs, _ = env.reset(seed=5 + k)
        for t in range(length):
            np.testing.assert_array_equal(demos.obs[start + t], obs)
            obs, reward, terminated, truncated, info = env.step(demos.action[start + t])
            assert demos.dense_reward[start + t] == info["dense_reward"]
            assert demos.reward[start + t] == reward
        assert terminated or truncated
        start += length


def _parse(argv: list[str]) -> argparse.Namespace:
    return build_parser().parse_args(argv)


def test_demos_show_prints_episodes_and_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`htspg demonstrations show FILE` describes the file; `--json` prints one JSON object."""
    path = tmp_path / "d.npz"
    _synthetic().save(path)
    assert main(["demonstrations", "show", str(path)]) == 0
    text = capsys.readouterr().out
    assert "2 episodes, 7 steps" in text and "htspg demonstrations make --seed 0" in text
    assert main(["demonstrations", "show", str(path), "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert obj["episodes"] == 2 and obj["provenance"]["seed"] == 0


def test_demos_make_arguments_default_to_the_shipped_file() -> None:
    """`demonstrations make` writes the packaged file unless told otherwise."""
    args = _parse(["demonstrations", "make"])
    assert Path(args.out) == DEFAULT_PATH
    assert (args.seed, args.episodes, args.target_return) == (0, 5, 1300.0)
    assert "episode 0" in describe(_synthetic())


def test_shipped_demonstrations_load_with_provenance() -> None:
    """The packaged file holds 5 Sparse Hopper episodes and says how it was made."""
    demos = Demonstrations.load()
    assert demos.episodes == 5
    assert demos.obs.shape == (demos.episode_length.sum(), 11)
    assert demos.action.shape == (demos.episode_length.sum(), 3)
    assert np.abs(demos.action).max() <= 1.0
    p = demos.provenance
    assert {"demonstrator", "versions", "mean_dense_return", "record_reset_seeds"} <= set(p)
    assert p["mean_dense_return"] == pytest.approx(demos.dense_return.mean())
    # the .json beside it is the file's provenance, with the command under its current name
    side = json.loads(DEFAULT_PATH.with_suffix(".json").read_text())
    assert p["command"] == "htspg demos make --seed 0"
    assert side.pop("command") == "htspg demonstrations make --seed 0"
    assert side.pop("command_as_run").startswith(p.pop("command"))
    assert side == p
    for command in ("htspg demonstrations make --seed 0", "htspg demos make --seed 0"):
        assert build_parser().parse_args(command.split()[1:]).demonstrations_command == "make"


def test_the_old_command_name_still_works_with_one_note(capsys: pytest.CaptureFixture) -> None:
    """`htspg demos` (htspg 0.1's name) runs `htspg demonstrations` with one deprecation line
    on stderr, and the help lists only the current name."""
    assert main(["demonstrations", "show", "--json"]) == 0
    current = capsys.readouterr()
    assert main(["demos", "show", "--json"]) == 0
    old = capsys.readouterr()
    assert old.out == current.out and current.err == ""
    assert old.err == "htspg: note: `htspg demos` is deprecated; it is `htspg demonstrations` now\n"
    help_text = build_parser().format_help()
    assert "demonstrations" in help_text and "demos" not in help_text
