"""SBX's SAC as a peer: the policy each config builds, its evaluation (seeded from the
evaluation stream, its training keys untouched), its parameter count and the extra it names."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from sbx.sac.policies import SACPolicy

from htspg.envs import make_task
from htspg.errors import HtspgError
from htspg.figures import catalog
from htspg.figures.catalog.describe import needs
from htspg.runs import sb3_trainer as peers
from htspg.runs.config import make_config
from htspg.runs.learners import peers_by_extra
from htspg.runs.peer_checkpoint import capture_random_state
from htspg.runs.peer_evaluation import evaluate_model, uses_jax
from htspg.sbx import HeavyTailedSACPolicy


def _model(policy: str, seed: int = 0, **fields: object) -> tuple[object, object]:
    config = make_config("mario", "sbx-sac", policy, max_env_steps=8, net_arch=(8, 8), **fields)
    return peers.make_model(peers.require_sbx(), config, make_task("mario"), seed)


def test_the_white_gaussian_is_sbxs_own_policy_and_the_others_are_htspgs() -> None:
    model, env = _model("gaussian")
    assert type(model.policy) is SACPolicy and uses_jax(model)
    assert peers.parameter_count(model) > 0
    env.close()
    for policy, fields in (("gaussian", {"squash_epsilon": 1e-6}), ("cauchy", {})):
        model, env = _model(policy, **fields)
        assert isinstance(model.policy, HeavyTailedSACPolicy)
        assert model.policy.family.name == policy
        assert model.policy.squash_epsilon == fields.get("squash_epsilon", 0.0)
        env.close()
    model, env = _model("student-t", noise_color=2.0)
    assert model.policy.colour is not None and model.policy.colour_settings["noise_color"] == 2.0
    assert peers.colour_of(model) is model.policy.colour
    env.close()


def test_evaluation_is_its_streams_and_leaves_the_training_keys() -> None:
    """Two evaluations from the same stream agree; SBX's keys are where they were after."""
    model, env = _model("cauchy")
    task = make_task("mario")
    before = capture_random_state(model)["jax_keys"]
    runs = [evaluate_model(model, task, np.random.default_rng(5), 4) for _ in range(2)]
    assert runs[0].mean_return == runs[1].mean_return
    after = capture_random_state(model)["jax_keys"]
    assert before.keys() == after.keys()
    assert all(np.array_equal(before[k], after[k]) for k in before)
    other = evaluate_model(model, task, np.random.default_rng(6), 4)
    assert other.mean_return != runs[0].mean_return
    env.close()


def test_a_bad_squash_epsilon_and_a_missing_sbx_name_the_way_out(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    with pytest.raises(HtspgError, match=r"squash_epsilon=-1.0 must be >= 0"):
        make_config("mario", "sbx-sac", "cauchy", max_env_steps=8, squash_epsilon=-1.0)
    monkeypatch.setitem(sys.modules, "sbx", None)  # import now raises ImportError
    with pytest.raises(HtspgError, match=r"install htspg\[sbx\]"):
        peers.require_libraries({"htspg", "sbx-sac"})


def test_the_map_names_both_extras_and_the_peers_list_their_extras() -> None:
    assert needs(catalog.figure("exploration-map")) == "needs htspg[sb3] and htspg[sbx]"
    assert peers_by_extra() == {"sb3": ["sb3-ppo", "sb3-sac"], "sbx": ["sbx-sac"]}
