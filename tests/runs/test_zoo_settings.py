"""rl-zoo3's tuned hyperparameters, read from rl-zoo3's own files for the peers' ``zoo``."""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from htspg.envs import make_task  # noqa: E402
from htspg.errors import HtspgError  # noqa: E402
from htspg.runs import sb3_trainer  # noqa: E402
from htspg.runs.config import make_config  # noqa: E402
from htspg.runs.train import train  # noqa: E402
from htspg.runs.zoo import zoo_entry, zoo_file, zoo_settings  # noqa: E402

# found, not imported (importing rl_zoo3 patches Gymnasium's wrappers for the session)
pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("rl_zoo3") is None,
    reason="rl-zoo3 is not installed (pip install -c constraints.txt '.[zoo]')",
)
MCC = "MountainCarContinuous-v0"


def _yaml(algo: str) -> dict:
    import yaml

    return yaml.safe_load(zoo_file(algo).read_text())[MCC]


def test_the_settings_are_rl_zoo3s_entry_turned_into_sb3_arguments() -> None:
    """policy_kwargs and normalize evaluated as rl_zoo3.train does; n_timesteps, n_envs,
    policy and normalize are not SB3 arguments."""
    entry = _yaml("sb3-ppo")
    ppo = zoo_settings("sb3-ppo", MCC)
    assert zoo_entry("sb3-ppo", MCC)[1] == entry == ppo.entry
    assert ppo.n_envs == entry.get("n_envs", 1)
    assert ppo.kwargs["n_steps"] == entry["n_steps"]
    assert ppo.kwargs["use_sde"] is True
    assert isinstance(ppo.kwargs["policy_kwargs"], dict)
    assert ppo.normalize == ({"gamma": entry["gamma"]} if entry.get("normalize") else None)
    assert not {"n_timesteps", "n_envs", "policy", "normalize"} & set(ppo.kwargs)
    sac = zoo_settings("sb3-sac", MCC)
    assert sac.kwargs["policy_kwargs"]["net_arch"] == [64, 64]
    assert sac.kwargs["train_freq"] == _yaml("sb3-sac")["train_freq"]


def test_an_env_rl_zoo3_has_not_tuned_is_an_error() -> None:
    with pytest.raises(HtspgError, match="no tuned sb3-ppo hyperparameters for htspg/Nope"):
        zoo_settings("sb3-ppo", "htspg/Nope-v0")


def test_a_zoo_ppo_run_normalizes_and_records_its_source(tmp_path: Path) -> None:
    """A tiny run of rl-zoo3's PPO on MountainCarContinuous: VecNormalize around one copy,
    gSDE, the entry in sb3.json; its evaluations see normalized observations."""
    sb3 = sb3_trainer.require_sb3()
    config = make_config(
        "mcc", "sb3-ppo", "gaussian", zoo=True, tag="zoo", seeds=(0,),
        max_env_steps=32, iterations=1_000_000, eval_every_steps=16, eval_episodes=1,
        final_eval_episodes=1,
    )  # fmt: skip
    model, env = sb3_trainer.make_model(sb3, config, make_task("mcc"), 0)
    assert model.get_vec_normalize_env() is not None and model.use_sde
    assert (model.n_envs, model.n_steps) == (1, _yaml("sb3-ppo")["n_steps"])
    env.close()
    summary = train(config, tmp_path, progress=False).summaries[0]
    folder = tmp_path / "mcc" / "sb3-ppo-gaussian-zoo" / "seed_0"
    record = json.loads((folder / "sb3.json").read_text())
    assert record["rl_zoo3"]["entry"] == _yaml("sb3-ppo") and record["normalized"]
    assert (folder / "vecnormalize.pkl").is_file() and (folder / "model.zip").is_file()
    with open(folder / "progress.csv", newline="") as f:
        assert [int(r["env_steps"]) for r in csv.DictReader(f)] == [0, 16, 32]
    assert summary["env_steps"] == 32


def test_the_figures_zoo_budgets_are_rl_zoo3s_own() -> None:
    from htspg.figures.catalog.beyond_paper import ZOO_BUDGETS

    for algo, steps in ZOO_BUDGETS.items():
        assert _yaml(algo)["n_timesteps"] == steps
