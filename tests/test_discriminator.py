"""LOGO's discriminator: labels, the guidance reward, and the Adam step."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from htspg.discriminator import AdamState, Discriminator, adam_step


def test_adam_step_equals_torch_adam() -> None:
    """Five steps of :func:`adam_step` equal ``torch.optim.Adam`` on the same gradients."""
    rng = np.random.default_rng(0)
    params = rng.normal(size=6)
    ref = torch.from_numpy(params.copy()).requires_grad_(True)
    opt = torch.optim.Adam([ref], lr=3e-4)
    state = AdamState(np.zeros(6), np.zeros(6), 0)
    for _ in range(5):
        grad = rng.normal(size=6)
        params, state = adam_step(params, grad, state, 3e-4)
        ref.grad = torch.from_numpy(grad.copy())
        opt.step()
    np.testing.assert_allclose(params, ref.detach().numpy(), rtol=0, atol=1e-15)
    assert state.step == 5


def _two_clouds(rng: np.random.Generator, n: int = 200) -> tuple[np.ndarray, np.ndarray]:
    policy = rng.normal(loc=1.0, scale=0.3, size=(n, 4))
    demos = rng.normal(loc=-1.0, scale=0.3, size=(n // 2, 4))
    return policy, demos


def test_labels_policy_one_demonstrations_zero() -> None:
    """Training pushes D towards 1 on the policy's pairs and 0 on the demonstrations', so the
    guidance reward −log D is larger on demonstration-like pairs."""
    rng = np.random.default_rng(1)
    policy_x, demo_x = _two_clouds(rng)
    disc = Discriminator(4, (16, 16))
    w = disc.initial_params(rng)
    assert np.allclose(disc.probability(w, policy_x), 0.5, atol=0.05)
    state = AdamState(np.zeros_like(w), np.zeros_like(w), 0)
    losses = []
    for _ in range(300):
        loss, grad = disc.loss_and_grad(w, policy_x, demo_x)
        losses.append(loss)
        w, state = adam_step(w, grad, state, 1e-2)
    assert losses[-1] < 0.1 * losses[0]
    assert disc.probability(w, policy_x).min() > 0.9
    assert disc.probability(w, demo_x).max() < 0.1
    assert disc.guidance_reward(w, demo_x).min() > disc.guidance_reward(w, policy_x).max()
    np.testing.assert_allclose(
        disc.guidance_reward(w, policy_x), -np.log(disc.probability(w, policy_x)), rtol=1e-9
    )


def test_loss_is_the_sum_of_two_mean_cross_entropies() -> None:
    """At D ≡ ½ (zero weights) the loss is 2 log 2 whatever the sizes of the two sets."""
    rng = np.random.default_rng(2)
    policy_x, demo_x = _two_clouds(rng)
    disc = Discriminator(4, (8,))
    loss, grad = disc.loss_and_grad(np.zeros(disc.num_params), policy_x, demo_x)
    assert loss == pytest.approx(2 * np.log(2))
    assert grad.shape == (disc.num_params,)


def test_one_step_moves_the_labels_apart() -> None:
    """A single Adam step at LOGO's rate raises D on the policy data and lowers it on demos."""
    rng = np.random.default_rng(3)
    policy_x, demo_x = _two_clouds(rng)
    disc = Discriminator(4)
    w = disc.initial_params(rng)
    _, grad = disc.loss_and_grad(w, policy_x, demo_x)
    w2, _ = adam_step(w, grad, AdamState(np.zeros_like(w), np.zeros_like(w), 0), 3e-4)
    assert disc.probability(w2, policy_x).mean() > disc.probability(w, policy_x).mean()
    assert disc.probability(w2, demo_x).mean() < disc.probability(w, demo_x).mean()
