"""Step-based batches of TRPO/LOGO, HT-SPG's guidance term and the behaviour-cloning warm start."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from dense_tasks import DenseReach

from htspg import imitation
from htspg.algorithms import HTSPG, LOGO, TRPO, Sampler
from htspg.demos import Demonstrations
from htspg.distributions import make_family
from htspg.envs.base import Array, Transition
from htspg.errors import HtspgError
from htspg.guidance import Guidance, GuidanceSettings
from htspg.imitation import behaviour_clone, clone, demo_log_likelihood, held_out_episodes
from htspg.policies import MLPLocation, Policy
from htspg.runs.config import make_config


class EndingReach(DenseReach):
    """Dense reach whose episodes end once the point is within 0.6 of the origin, so that
    trajectory lengths, and hence the chunks a seed needs, differ between seeds."""

    def step(self, state: Array, action: Array) -> Transition:
        """As DenseReach, terminating near the origin."""
        tr = super().step(state, action)
        return Transition(
            tr.next_state, tr.reward, np.linalg.norm(tr.next_state, axis=1) < 0.6, tr.events
        )


class SilentReach(DenseReach):
    """Dense reach with no reward at all: only a guidance term can move the policy."""

    def step(self, state: Array, action: Array) -> Transition:
        """As DenseReach, with zero reward."""
        tr = super().step(state, action)
        return Transition(tr.next_state, np.zeros(len(state)), tr.terminated, tr.events)


def _reach_demonstrations() -> Demonstrations:
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, size=(400, 2))
    zeros = np.zeros(400)
    return Demonstrations(obs, -0.8 * obs, zeros, zeros, zeros, np.array([200, 200]))


def _policy(task: DenseReach, learn_scale: bool = True) -> Policy:
    return Policy(
        make_family("cauchy"), MLPLocation(task.obs_dim, task.act_dim, (16, 16)), 0.5, learn_scale
    )


def _sampler(task: DenseReach, policy: Policy, seeds: tuple[int, ...]) -> Sampler:
    rngs = [np.random.default_rng(s) for s in seeds]
    return Sampler(task, policy, rngs, 4, 0.99, _reach_demonstrations())


def _theta0(policy: Policy, seeds: tuple[int, ...]) -> Array:
    return np.stack([policy.initial_params(np.random.default_rng(50 + s)) for s in seeds])


# --- step-based batches -----------------------------------------------------------------


def test_min_batch_steps_draws_chunks_until_each_seed_has_enough() -> None:
    """Each seed simulates at least ``min_batch_steps`` steps in whole chunks of B, and the
    last chunk was needed: without it the seed would be short."""
    task = EndingReach()
    policy = _policy(task)
    seeds = (0, 1, 2)
    algo = TRPO(value_hidden=(8,), min_batch_steps=300)
    state = algo.initial_state(_theta0(policy, seeds))
    _, stats = algo.iterate(state, _sampler(task, policy, seeds))
    assert (stats.env_steps >= 300).all()
    assert (stats.trajectories % 4 == 0).all()
    assert (stats.env_steps < 300 + 4 * task.max_episode_steps).all()
    assert stats.batch.batch_size == 4  # the first chunk, for training curves


def test_step_based_seed_alone_equals_seed_in_a_group(tmp_path: Path) -> None:
    """With chunks drawn per seed, seed 1's LOGO run does not depend on the seeds beside it,
    though the seeds draw different numbers of trajectories."""
    task = EndingReach()
    policy = _policy(task)

    def run(seeds: tuple[int, ...]) -> tuple[dict, list]:
        algo = LOGO(value_hidden=(8,), discriminator_hidden=(8,), min_batch_steps=250)
        state, sampler, counts = algo.initial_state(_theta0(policy, seeds)), None, []
        sampler = _sampler(task, policy, seeds)
        for _ in range(2):
            state, stats = algo.iterate(state, sampler)
            counts.append(stats.trajectories.tolist())
        return state, counts

    group, counts = run((0, 1, 3))
    alone, counts1 = run((1,))
    for key in group:
        np.testing.assert_array_equal(group[key][1], alone[key][0])
    assert [c[1] for c in counts] == [c[0] for c in counts1]


def test_config_fields_reach_the_algorithms() -> None:
    """max_kl, min_batch_steps and δ0 from the config end up in TRPO and LOGO."""
    from htspg.runs.native import build

    config = make_config(
        "hopper", "logo", "gaussian", max_kl=0.02, delta0=0.005, min_batch_steps=2000
    )
    algo = build(config).algorithm
    assert isinstance(algo, LOGO)
    assert (algo.max_kl, algo.delta0, algo.min_batch_steps) == (0.02, 0.005, 2000)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"max_kl": 0.0}, "max_kl"),
        ({"delta0": -1.0}, "delta0"),
        ({"min_batch_steps": -5}, "min_batch_steps"),
        ({"bc_steps": -1}, "bc_steps"),
        ({"guidance": -0.1}, "guidance"),
        ({"demonstrations": "no/such/file.npz"}, "does not exist"),
    ],
)
def test_bad_values_are_refused(overrides: dict, message: str) -> None:
    """Each new field is validated with a message naming it."""
    with pytest.raises(HtspgError, match=message):
        make_config("hopper", "htspg", "cauchy", **overrides)


def test_guidance_is_an_htspg_option() -> None:
    """The guidance term belongs to HT-SPG; LOGO has its own δ0."""
    with pytest.raises(HtspgError, match="guidance is a parameter of htspg, not of logo"):
        make_config("hopper", "logo", "gaussian", guidance=0.1)


# --- HT-SPG's guidance term -------------------------------------------------------------


def _htspg(tmp_path: Path, guidance: float) -> HTSPG:
    """Guided HT-SPG with a small discriminator (its guidance built ahead, as the first
    iteration would, but with 8 hidden units instead of LOGO's 128-128)."""
    algo = HTSPG(lr=1e-2, guidance=guidance)
    demos = _reach_demonstrations()
    settings = GuidanceSettings(discriminator_hidden=(8,))
    algo._guidance = Guidance(settings, DenseReach(), demos.obs, demos.action)
    return algo


def test_guidance_off_is_plain_htspg(tmp_path: Path) -> None:
    """``guidance=0`` keeps HT-SPG's state and steps exactly."""
    task = DenseReach()
    policy = _policy(task, learn_scale=False)
    plain, off = HTSPG(lr=1e-2), _htspg(tmp_path, 0.0)
    a = plain.iterate(plain.initial_state(_theta0(policy, (0,))), _sampler(task, policy, (0,)))
    b = off.iterate(off.initial_state(_theta0(policy, (0,))), _sampler(task, policy, (0,)))
    assert set(a[0]) == set(b[0]) == {"theta", "theta_prev", "tracking"}
    for key in a[0]:
        np.testing.assert_array_equal(a[0][key], b[0][key])


def test_guidance_moves_the_policy_without_any_reward(tmp_path: Path) -> None:
    """On a task with zero reward, HT-SPG alone does not move; with the guidance term it
    does, its discriminator takes an Adam step, and w stays w0 during the warm-up."""
    task = SilentReach()
    policy = _policy(task, learn_scale=False)
    theta0 = _theta0(policy, (0, 1))
    plain = HTSPG(lr=1e-2)
    after_plain, _ = plain.iterate(plain.initial_state(theta0), _sampler(task, policy, (0, 1)))
    np.testing.assert_array_equal(after_plain["theta"], theta0)
    guided = _htspg(tmp_path, 0.5)
    state, stats = guided.iterate(guided.initial_state(theta0), _sampler(task, policy, (0, 1)))
    assert (np.linalg.norm(state["theta"] - theta0, axis=1) > 0).all()
    np.testing.assert_array_equal(state["disc_step"], [1, 1])
    np.testing.assert_array_equal(state["weight"], [0.5, 0.5])
    assert stats.batch.reward.sum() == 0.0  # curves report the task's own reward


def test_guided_seed_alone_equals_seed_in_a_group(tmp_path: Path) -> None:
    """Seed 1's guided HT-SPG run does not depend on the seeds beside it."""
    task = DenseReach()
    policy = _policy(task, learn_scale=False)

    def run(seeds: tuple[int, ...]) -> dict:
        algo = _htspg(tmp_path, 0.3)
        state, sampler = algo.initial_state(_theta0(policy, seeds)), _sampler(task, policy, seeds)
        for _ in range(2):
            state, _ = algo.iterate(state, sampler)
        return state

    group, alone = run((0, 1)), run((1,))
    for key in group:
        np.testing.assert_array_equal(group[key][1], alone[key][0])


# --- behaviour-cloning warm start -------------------------------------------------------


def test_behaviour_cloning_fits_the_demonstrations(tmp_path: Path) -> None:
    """The warm start raises the demonstrations' log-likelihood, brings the mean action close
    to the demonstrator's, and is a deterministic function of θ0."""
    task = DenseReach()
    policy = _policy(task, learn_scale=False)
    demos = _reach_demonstrations()
    theta0 = _theta0(policy, (0,))[0]
    fitted = behaviour_clone(policy, theta0, demos, steps=300, lr=1e-2)
    assert demo_log_likelihood(policy, fitted, demos) > demo_log_likelihood(policy, theta0, demos)
    rows = np.zeros(len(demos.obs), dtype=np.int64)
    error = np.mean((policy.numpy_mean_action(fitted[None], demos.obs, rows) - demos.action) ** 2)
    assert error < 0.01
    np.testing.assert_array_equal(fitted, behaviour_clone(policy, theta0, demos, 300, 1e-2))


def test_bc_warm_start_changes_the_initial_parameters(tmp_path: Path) -> None:
    """`train` with ``bc_warm_start`` starts Sparse Hopper's HT-SPG from the BC fit of the
    packaged demonstrations: the iteration-0 evaluation differs from a cold start's."""
    from htspg.runs.files import read_progress
    from htspg.runs.train import train

    common = dict(
        iterations=1, batch_size=1, hidden=(8,), eval_every=1, eval_episodes=1,
        final_eval_episodes=1, bc_steps=20,
    )  # fmt: skip
    rows = {}
    for warm in (False, True):
        config = make_config("hopper", "htspg", "cauchy", bc_warm_start=warm, **common)
        train(config, tmp_path / str(warm), progress=False)
        rows[warm] = read_progress(next((tmp_path / str(warm)).rglob("progress.csv")))[0]
    assert rows[True]["theta_norm"] != rows[False]["theta_norm"]


def _old_behaviour_clone(policy: Policy, theta0: Array, demos: Demonstrations) -> Array:
    """The fixed-steps warm start as htspg wrote it before the converged mode (300 steps)."""
    import torch

    action = np.clip(demos.action, -1.0, 1.0)
    obs_t, action_t = torch.from_numpy(demos.obs), torch.from_numpy(action)
    theta = torch.tensor(theta0, dtype=torch.float64, requires_grad=True)
    optimizer = torch.optim.Adam([theta], lr=1e-3)
    rows = np.zeros(len(obs_t), dtype=np.int64)
    for _ in range(300):
        optimizer.zero_grad()
        (-policy.log_prob(theta[None], obs_t, action_t, rows).mean()).backward()
        optimizer.step()
    return theta.detach().numpy().copy()


def _shifted_demonstrations() -> Demonstrations:
    """Three 150-step episodes: the first two act a = −0.8 s, the held-out third a = −0.3 s,
    so the held-out log-likelihood peaks on the way and then falls."""
    rng = np.random.default_rng(4)
    obs = rng.uniform(-1, 1, size=(450, 2))
    action = -0.8 * obs
    action[300:] = -0.3 * obs[300:]
    zeros = np.zeros(450)
    return Demonstrations(obs, action, zeros, zeros, zeros, np.array([150, 150, 150]))


def _episodes(demos: Demonstrations, keep: list[int]) -> Demonstrations:
    episode = np.repeat(np.arange(demos.episodes), demos.episode_length)
    rows = np.isin(episode, keep)
    pick = lambda x: x[rows]  # noqa: E731
    return Demonstrations(
        pick(demos.obs), pick(demos.action), pick(demos.reward), pick(demos.dense_reward),
        pick(demos.x_position), demos.episode_length[keep],
    )  # fmt: skip


def test_the_fixed_steps_warm_start_is_unchanged() -> None:
    """bc_holdout = 0 (the default) is the old warm start exactly: 300 Adam steps on every
    demonstration step, the last parameters; its record says so."""
    task = DenseReach()
    policy = _policy(task, learn_scale=True)
    demos = _reach_demonstrations()
    theta0 = _theta0(policy, (0,))[0]
    fit = clone(policy, theta0, demos, 300)
    np.testing.assert_array_equal(fit.theta, _old_behaviour_clone(policy, theta0, demos))
    np.testing.assert_array_equal(behaviour_clone(policy, theta0, demos), fit.theta)
    assert (fit.steps_run, fit.best_step, fit.holdout) == (300, 300, None)
    assert fit.train.steps == 400 and fit.train.episodes == [0, 1]
    assert fit.train.log_likelihood == pytest.approx(demo_log_likelihood(policy, fit.theta, demos))


def test_held_out_episodes_are_the_last_whole_ones() -> None:
    """round(fraction × E) episodes, at least one, never all; none for 0; one episode alone
    cannot be split."""
    assert held_out_episodes(5, 0.0) == []
    assert held_out_episodes(5, 0.2) == [4]
    assert held_out_episodes(5, 0.01) == [4]
    assert held_out_episodes(5, 0.5) == [3, 4]
    assert held_out_episodes(5, 0.99) == [1, 2, 3, 4]
    with pytest.raises(HtspgError, match="bc_holdout=0.2 needs at least 2 demonstration"):
        held_out_episodes(1, 0.2)


def test_the_converged_warm_start_keeps_the_best_held_out_parameters() -> None:
    """With a held-out episode: Adam on the other episodes only (the fixed-steps fit of those
    episodes, step for step), stopped ``patience`` steps after the best held-out
    log-likelihood, and the parameters of that step kept and recorded."""
    task = DenseReach()
    policy = _policy(task, learn_scale=False)
    demos = _shifted_demonstrations()
    theta0 = _theta0(policy, (0,))[0]
    fit = clone(policy, theta0, demos, steps=3000, holdout=0.3, patience=25, lr=1e-2)
    assert fit.holdout is not None and fit.holdout.episodes == [2]
    assert fit.train.episodes == [0, 1] and fit.train.steps == 300
    assert 0 < fit.best_step < fit.steps_run == fit.best_step + 25 < 3000  # stopped early
    train_only, held = _episodes(demos, [0, 1]), _episodes(demos, [2])
    at = {k: behaviour_clone(policy, theta0, train_only, k, 1e-2) for k in range(fit.steps_run + 1)}
    np.testing.assert_array_equal(fit.theta, at[fit.best_step])
    held_ll = {k: demo_log_likelihood(policy, th, held) for k, th in at.items()}
    assert max(held_ll.values()) == held_ll[fit.best_step] == fit.holdout.log_likelihood
    # the fit went on improving the training episodes, but not the held-out one
    assert demo_log_likelihood(policy, at[fit.steps_run], train_only) > fit.train.log_likelihood
    rows = np.zeros(150, dtype=np.int64)
    mean = policy.numpy_mean_action(fit.theta[None], held.obs, rows)
    assert fit.holdout.mse == pytest.approx(np.mean((mean - held.action) ** 2))
    record = json.loads(json.dumps(fit.record(holdout=0.3)))
    assert record["best_step"] == fit.best_step and record["holdout"]["episodes"] == [2]


def test_the_unseen_score_refits_without_the_last_fitted_episode() -> None:
    """unseen_quality: the same rule fitted on episode 0, stopped on episode 2, scores episode
    1, which chose nothing; the converged fit itself is not touched by it."""
    task = DenseReach()
    policy = _policy(task, learn_scale=False)
    demos = _shifted_demonstrations()
    theta0 = _theta0(policy, (0,))[0]
    args = (policy, theta0, demos, 3000, 0.3, 25, 1e-2)
    fit = clone(*args)
    unseen = imitation.unseen_quality(*args)
    assert unseen is not None and unseen.episodes == [1] and unseen.steps == 150
    # the same rule on episodes 0 and 2 (its held-out one) gives the parameters it scored
    refit = clone(policy, theta0, _episodes(demos, [0, 2]), 3000, 0.5, 25, 1e-2)
    assert unseen.log_likelihood == demo_log_likelihood(policy, refit.theta, _episodes(demos, [1]))
    recorded = fit.with_unseen(unseen)
    np.testing.assert_array_equal(recorded.theta, fit.theta)
    assert recorded.record()["unseen"] == vars(unseen)
    assert {k: v for k, v in recorded.record().items() if k != "unseen"} == {
        k: v for k, v in fit.record().items() if k != "unseen"
    }
    # nothing held out, or one fitted episode only: no unseen episode to score
    assert imitation.unseen_quality(policy, theta0, demos, 300, 0.0) is None
    assert imitation.unseen_quality(policy, theta0, _episodes(demos, [0, 2]), 300, 0.5) is None


def test_bc_warm_start_to_convergence_is_recorded_and_is_iteration_0(tmp_path: Path) -> None:
    """`train` with ``bc_holdout`` writes each seed's fit to bc.json (the held-out episode,
    log-likelihoods, MSEs, steps run and kept), and iteration 0 of progress.csv is the
    evaluation of that warm-start policy, in both modes."""
    from htspg.runs.files import read_progress
    from htspg.runs.native import build
    from htspg.runs.train import train

    common = dict(
        iterations=1, batch_size=1, hidden=(8,), eval_every=1, eval_episodes=1,
        final_eval_episodes=1, bc_warm_start=True, bc_steps=60, bc_holdout=0.2, bc_patience=5,
    )  # fmt: skip
    config = make_config("hopper", "htspg", "cauchy", **common)
    train(config, tmp_path, progress=False)
    folder = next(tmp_path.rglob("seed_0"))
    record = json.loads((folder / "bc.json").read_text())
    assert record["holdout"]["episodes"] == [4] and record["train"]["episodes"] == [0, 1, 2, 3]
    assert record["unseen"]["episodes"] == [3] and record["unseen"]["steps"] == 843
    assert (record["max_steps"], record["holdout"]["steps"]) == (60, 702)
    assert 0 <= record["best_step"] <= record["steps_run"] <= 60
    comp = build(config)
    theta0 = comp.policy.initial_params(np.random.Generator(np.random.PCG64(
        np.random.SeedSequence(0).spawn(6)[0])))  # fmt: skip
    assert comp.demonstrations is not None
    fit = clone(comp.policy, theta0, comp.demonstrations, 60, 0.2, 5)
    assert record["best_step"] == fit.best_step
    row0 = read_progress(folder / "progress.csv")[0]
    assert row0["iteration"] == 0 and row0["env_steps"] == 0
    assert row0["theta_norm"] == float(np.linalg.norm(fit.theta))
    assert row0["eval_episode_length"] is not None and row0["eval_det_episode_length"] is not None


# --- the labelled variants: a constant guidance weight --------------------------------


class PaidReach(DenseReach):
    """Dense reach paying +1 every step: a batch's mean return is its mean length, which
    beats the return history's mean (it starts at [0]) often, so LOGO's rule decays w."""

    def step(self, state: Array, action: Array) -> Transition:
        """As DenseReach, with reward 1."""
        tr = super().step(state, action)
        return Transition(tr.next_state, np.ones(len(state)), tr.terminated, tr.events)


@pytest.mark.parametrize("schedule", ["logo", "constant"])
def test_a_constant_guidance_weight_does_not_decay(schedule: str) -> None:
    """guidance_schedule="constant" keeps w_k = w_0 through iterations where LOGO's δ rule
    (warm-up 0 here) decays it on the returns' fluctuations alone; the discriminator is
    trained either way, and the weight stays in the checkpointed state."""
    task = PaidReach()
    policy = _policy(task, learn_scale=False)
    algo = HTSPG(lr=1e-3, guidance=0.5, guidance_schedule=schedule)
    demos = _reach_demonstrations()
    settings = GuidanceSettings(discriminator_hidden=(8,), warmup=0)
    algo._guidance = Guidance(settings, task, demos.obs, demos.action)
    state = algo.initial_state(_theta0(policy, (0, 1)))
    sampler = _sampler(task, policy, (0, 1))
    for _ in range(6):
        state, _ = algo.iterate(state, sampler)
    np.testing.assert_array_equal(state["disc_step"], [6, 6])
    if schedule == "constant":
        np.testing.assert_array_equal(state["weight"], [0.5, 0.5])
    else:
        assert (state["weight"] < 0.5 * 0.95**2).all()
