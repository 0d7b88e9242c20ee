"""LOGO (docs/design.md §4): the discriminator's data and the two trust-region steps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from dense_tasks import DenseReach

from htspg.algorithms import LOGO, Sampler, make_algorithm
from htspg.demos import Demonstrations
from htspg.distributions import make_family
from htspg.envs.base import Array, Transition
from htspg.errors import HtspgError
from htspg.policies import MLPLocation, Policy
from htspg.trust_region import mean_kl


def test_defaults_are_logos_hopper_settings() -> None:
    """δ0 0.01, K_δ 50, decay 0.95, window 10, D 128-128 at Adam 3e-4, max KL 0.01."""
    algo = make_algorithm("logo")
    assert isinstance(algo, LOGO)
    assert (algo.delta0, algo.warmup, algo.decay, algo.window) == (0.01, 50, 0.95, 10)
    assert (algo.discriminator_hidden, algo.discriminator_lr, algo.max_kl) == (
        (128, 128),
        3e-4,
        0.01,
    )


# --- iterations on a small task with synthetic demonstrations ---------------------------


class SilentReach(DenseReach):
    """DenseReach that never pays: only the guidance step can teach anything."""

    def step(self, state: Array, action: Array) -> Transition:
        """DenseReach's motion with zero reward."""
        tr = super().step(state, action)
        return Transition(tr.next_state, np.zeros(len(state)), tr.terminated, tr.events)


def _reach_demonstrations() -> Demonstrations:
    """Demonstrations of the reach task: head for the origin, ``a = −0.8 p`` (inside the
    action bounds, so that clipping cannot make two different policies look alike)."""
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, size=(500, 2))
    action = -0.8 * obs
    zeros = np.zeros(500)
    return Demonstrations(obs, action, zeros, zeros, zeros, np.array([250, 250]))


def _setup(
    tmp_path: Path, seeds: tuple[int, ...], task: DenseReach | None = None, **hyper: float
) -> tuple[LOGO, Sampler, dict]:
    task = task or DenseReach()
    location = MLPLocation(task.obs_dim, task.act_dim, (16, 16))
    policy = Policy(make_family("cauchy"), location, 0.5, learn_scale=True)
    theta0 = np.stack([policy.initial_params(np.random.default_rng(50 + s)) for s in seeds])
    rngs = [np.random.default_rng(s) for s in seeds]
    sampler = Sampler(task, policy, rngs, 4, 0.99, _reach_demonstrations())
    algo = LOGO(
        value_hidden=(16, 16),
        discriminator_hidden=(16, 16),
        **hyper,
    )
    return algo, sampler, algo.initial_state(theta0)


def test_state_holds_every_network_and_the_schedule(tmp_path: Path) -> None:
    """After an iteration the state has the value, guidance value and discriminator weights,
    Adam's moments, δ, the history and the iteration count, all with a seed axis."""
    algo, sampler, state = _setup(tmp_path, (0, 1))
    state, stats = algo.iterate(state, sampler)
    assert state["disc"].shape == state["disc_m"].shape == state["disc_v"].shape
    assert state["disc"].shape[0] == 2 and state["disc"].shape[1] > 0
    assert state["value"].shape == state["guide_value"].shape
    np.testing.assert_array_equal(state["disc_step"], [1, 1])
    np.testing.assert_array_equal(state["iteration"], [1, 1])
    np.testing.assert_array_equal(state["delta"], [0.01, 0.01])
    np.testing.assert_array_equal(
        state["history"][:, 1], stats.batch.per_seed(stats.batch.episode_return)
    )


def test_guidance_step_stays_within_delta(tmp_path: Path) -> None:
    """With the same batch, the guidance step moves θ from where the improvement step left it
    (the run with guidance switched off) by a mean KL of at most δ0."""
    off, sampler_off, state_off = _setup(tmp_path, (0,), delta0=5e-7)
    on, sampler_on, state_on = _setup(tmp_path, (0,), delta0=0.005)
    after_off, _ = off.iterate(state_off, sampler_off)
    after_on, stats = on.iterate(state_on, sampler_on)
    kl = mean_kl(
        sampler_on.policy,
        torch.from_numpy(after_off["theta"][0]),
        torch.from_numpy(after_on["theta"][0]),
        torch.from_numpy(stats.batch.obs),
    )
    assert 0 < float(kl) <= 0.005
    np.testing.assert_array_equal(after_off["disc"], after_on["disc"])


def test_demonstrations_of_another_task_are_refused(tmp_path: Path) -> None:
    """Demonstrations whose observation or action size differs from the task's are an error
    naming the file, when the runner loads them."""
    from htspg.runs.native import load_demonstrations

    zeros = np.zeros(4)
    path = tmp_path / "hopper_like.npz"
    Demonstrations(np.zeros((4, 11)), np.zeros((4, 3)), zeros, zeros, zeros, np.array([4])).save(
        path
    )
    with pytest.raises(HtspgError, match=f"{path}.*task dense-reach has 2 and 2"):
        load_demonstrations(str(path), DenseReach())


def test_logo_without_demonstrations_is_an_error(tmp_path: Path) -> None:
    """LOGO's sampler must carry demonstrations."""
    algo, sampler, state = _setup(tmp_path, (0,))
    sampler.demonstrations = None
    with pytest.raises(HtspgError, match="LOGO needs demonstrations"):
        algo.iterate(state, sampler)


def test_seed_alone_equals_seed_in_a_group(tmp_path: Path) -> None:
    """Seed 1's run does not depend on the seeds beside it."""
    algo, sampler, state = _setup(tmp_path, (0, 1))
    for _ in range(2):
        state, _ = algo.iterate(state, sampler)
    algo1, sampler1, state1 = _setup(tmp_path, (1,))
    for _ in range(2):
        state1, _ = algo1.iterate(state1, sampler1)
    for key in state:
        np.testing.assert_array_equal(state[key][1], state1[key][0])


@pytest.mark.slow
def test_guidance_alone_imitates_the_demonstrations(tmp_path: Path) -> None:
    """With no environment reward and the improvement step switched off (max KL 1e-12), the
    guidance steps bring the policy's mean action closer to the demonstrator's on the
    demonstration states, for each of two seeds (a faster discriminator than LOGO's 3e-4, so
    that 100 iterations suffice)."""
    algo, sampler, state = _setup(
        tmp_path, (0, 1), SilentReach(), delta0=0.02, discriminator_lr=1e-2, max_kl=1e-12
    )
    sampler.batch_size = 8
    demos = _reach_demonstrations()
    rows = np.zeros(len(demos.obs), dtype=np.int64)

    def imitation_error(theta: np.ndarray) -> float:
        mu = sampler.policy.numpy_mean_action(theta[None], demos.obs, rows)
        return float(np.mean((np.clip(mu, -1, 1) - demos.action) ** 2))

    before = [imitation_error(theta) for theta in state["theta"]]
    for _ in range(100):
        state, _ = algo.iterate(state, sampler)
    after = [imitation_error(theta) for theta in state["theta"]]
    assert all(a < 0.75 * b for a, b in zip(after, before, strict=True)), (before, after)


def test_trains_on_sparse_hopper_with_the_shipped_demonstrations(tmp_path: Path) -> None:
    """`train` runs LOGO on Sparse Hopper with the packaged demonstrations and checkpoints
    the discriminator and the schedule."""
    from htspg.runs.config import make_config
    from htspg.runs.files import load_checkpoint
    from htspg.runs.train import train

    config = make_config(
        "hopper",
        "logo",
        "gaussian",
        iterations=2,
        batch_size=2,
        hidden=(8,),
        eval_every=2,
        eval_episodes=1,
        final_eval_episodes=1,
        checkpoint_every=1,
    )
    result = train(config, tmp_path, progress=False)
    assert result.summaries[0]["iterations"] == 2
    arrays, _ = load_checkpoint(next(tmp_path.rglob("checkpoint.npz")))
    assert arrays["state_disc"].size > 0
    np.testing.assert_array_equal(arrays["state_iteration"], 2)
