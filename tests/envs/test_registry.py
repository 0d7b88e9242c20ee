"""The task registry: every registered task meets the same contract, and a user's task joins.

The tasks checked come from ``htspg.envs.TASKS``, so a task registered in ``htspg.envs`` is
checked here without a line of its own; a toy task defined below goes through the same
checks after :func:`register_task`. Hopper steps are few: building its MuJoCo model and
stepping it are the slow part.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
from collections.abc import Iterator
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from htspg.distributions import family_names, family_params
from htspg.envs import (
    ENV_IDS,
    TASKS,
    BatchedTask,
    BatchedTaskEnv,
    Transition,
    canonical_env_name,
    make_task,
    register_envs,
    register_task,
)
from htspg.envs.base import Array, float_field
from htspg.errors import HtspgError
from htspg.params import params_of
from htspg.runs.config import TrainConfig
from htspg.runs.folder import progress_columns
from htspg.runs.learners import learner_names, params_class

NAMES = list(TASKS)
SEEDS = [0, 3]
#: steps of the short rollouts; Hopper's random walks fall within a few dozen anyway
STEPS = 40


def _in_bound_actions(task: BatchedTask, rng: np.random.Generator, steps: int) -> np.ndarray:
    """Actions within the action bounds, where both forms must agree exactly (Hopper's
    Gymnasium face lets the dense reward's control cost see an unclipped action), rounded to
    float32 values (an agent's actions) but float64, so both forms compute in float64."""
    actions = rng.uniform(task.action_low, task.action_high, (steps, task.act_dim))
    return actions.astype(np.float32).astype(np.float64)


def _face(cls: type[BatchedTask]) -> type:
    """The Gymnasium face class that the task's entry point names."""
    module, _, attr = cls.entry_point.partition(":")
    return getattr(importlib.import_module(module), attr)


def check_declaration(name: str) -> None:
    """The class attributes other modules read are there and agree with each other."""
    cls = TASKS[name]
    cls.check_declaration()
    assert cls.name == name and canonical_env_name(cls.env_id) == name
    assert type(make_task(cls.env_id)) is cls
    assert cls.title and cls.success_label
    assert cls.success_event in cls.event_reduce
    assert cls.trap_event is None or cls.trap_event in cls.event_reduce
    assert bool(cls.trap_label) == (cls.trap_event is not None)
    task = make_task(name)
    assert set(cls.metrics) <= set(progress_columns(task))
    assert all(column.startswith("eval_") and label for column, label in cls.metrics.items())
    assert cls.budget >= 1 and 0 < cls.quick_factor <= 1
    assert isinstance(cls.suite, str) and isinstance(cls.renderable, bool)
    # defaults name run-level fields or hyperparameters some algorithm or family takes
    known = {f.name for f in dataclasses.fields(TrainConfig)}
    known |= {p.name for a in learner_names() for p in params_of(params_class(a))}
    known |= {p.name for f in family_names() for p in family_params(f)}
    assert set(cls.defaults) <= known
    assert set(cls.algorithm_defaults) <= set(learner_names())
    for values in cls.algorithm_defaults.values():
        assert set(values) <= known
    spec = gym.registry[cls.env_id]
    assert spec.entry_point == cls.entry_point
    assert spec.max_episode_steps == cls.max_episode_steps


def check_params(name: str) -> None:
    """Parameters are a frozen dataclass; config() is them plus the declared extras."""
    cls = TASKS[name]
    task = make_task(name)
    assert isinstance(task.params, cls.Params) and task.params == cls.Params()
    config = task.config()
    assert config == {**dataclasses.asdict(task.params), **cls.config_extras}
    assert list(config) == [f.name for f in dataclasses.fields(cls.Params)] + list(
        cls.config_extras
    )
    json.dumps(config)  # run folders write it as JSON
    if not dataclasses.fields(cls.Params):  # a task as shipped elsewhere: nothing to set
        with pytest.raises(ValueError, match="no parameter nope; allowed: none"):
            make_task(name, nope=1.0)
        with pytest.raises((TypeError, ValueError)):
            gym.make(cls.env_id, nope=1.0)
        return
    field = dataclasses.fields(cls.Params)[0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(task.params, field.name, getattr(task.params, field.name))
    # the same parameters by keyword, as an instance, or as an instance with overrides
    by_keyword = make_task(name, **dataclasses.asdict(task.params))
    assert by_keyword.params == task.params
    assert cls(cls.Params()).params == task.params
    assert cls(cls.Params(), **{field.name: getattr(task.params, field.name)}).params == task.params
    with pytest.raises(ValueError, match=f"no parameter nope; allowed: {field.name}"):
        make_task(name, nope=1.0)
    with pytest.raises(TypeError, match="by keyword"):
        cls(getattr(task.params, field.name))  # a positional parameter value
    face = _face(cls)
    if issubclass(face, BatchedTaskEnv):  # Hopper's face is Gymnasium's HopperEnv
        assert face.task_class is cls
        with pytest.raises(TypeError, match="by keyword"):
            face(getattr(task.params, field.name))
    # the Gymnasium face takes the task's parameters as its keyword arguments
    gym.make(cls.env_id, **dataclasses.asdict(task.params)).close()
    with pytest.raises((TypeError, ValueError)):
        gym.make(cls.env_id, nope=1.0)


def check_gymnasium(name: str) -> None:
    """Gymnasium's env checker accepts the env ``gym.make`` builds."""
    env = gym.make(TASKS[name].env_id)
    check_env(env.unwrapped, skip_render_check=True)
    assert isinstance(env.observation_space, gym.spaces.Box)
    assert isinstance(env.action_space, gym.spaces.Box)
    env.close()


def check_forms_agree(name: str, seed: int) -> None:
    """The batched task and ``gym.make(env_id)`` agree transition by transition."""
    task = make_task(name)
    env = gym.make(task.env_id)
    obs, _ = env.reset(seed=seed)
    state = task.initial_state(task.face_rng(seed), 1)
    assert state.shape == (1, task.state_dim)
    np.testing.assert_allclose(obs, task.observe(state)[0], rtol=0, atol=1e-6)
    steps = min(STEPS, task.max_episode_steps)
    for t, action in enumerate(_in_bound_actions(task, np.random.default_rng(seed), steps)):
        obs, reward, terminated, truncated, info = env.step(action)
        tr = task.step(state, action[None, :])
        assert isinstance(tr, Transition) and set(tr.events) == set(task.event_reduce)
        state = tr.next_state
        assert obs.shape == (task.obs_dim,)
        np.testing.assert_allclose(obs, task.observe(state)[0], rtol=0, atol=1e-6)
        assert reward == tr.reward[0]
        assert terminated == bool(tr.terminated[0])
        assert truncated == (t == task.max_episode_steps - 1 and not terminated)
        for key in set(info) & set(tr.events):  # the events the face reports in `info`
            assert info[key] == tr.events[key][0], key
        if terminated or truncated:
            break
    env.close()


def check_gymnasium_seeding(name: str) -> None:
    """Two Gymnasium episodes with the same seed are identical; another seed differs."""

    def run(seed: int) -> tuple[np.ndarray, np.ndarray]:
        env = gym.make(TASKS[name].env_id)
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        observations, rewards = [obs], []
        for _ in range(STEPS):
            obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            observations.append(obs)
            rewards.append(reward)
            if terminated or truncated:
                break
        env.close()
        return np.array(observations), np.array(rewards)

    (obs_a, rew_a), (obs_b, rew_b), (obs_c, _) = run(5), run(5), run(6)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    assert obs_a.shape != obs_c.shape or not np.array_equal(obs_a, obs_c)


def check_batched_seeding(name: str) -> None:
    """The batched form draws only from the rng it is given: same seed, same arrays; and
    ``initial_state(rng, n)`` equals n successive single draws."""
    task = make_task(name)

    def run(seed: int) -> list[np.ndarray]:
        rng = np.random.default_rng(seed)
        state = task.initial_state(rng, 4)
        out = [task.observe(state)]
        for _ in range(20):
            action = rng.normal(0.0, 2.0 * task.action_high[0], size=(4, task.act_dim))
            tr = task.step(state, action)
            state = tr.next_state
            out += [task.observe(state), tr.reward, tr.terminated, *tr.events.values()]
        return out

    first, second, other = run(3), run(3), run(4)
    assert all(np.array_equal(x, y) for x, y in zip(first, second, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(first, other, strict=True))
    batch = task.initial_state(np.random.default_rng(9), 4)
    rng = np.random.default_rng(9)
    singles = np.concatenate([task.initial_state(rng, 1) for _ in range(4)])
    np.testing.assert_array_equal(batch, singles)


CHECKS = [
    check_declaration,
    check_params,
    check_gymnasium,
    check_gymnasium_seeding,
    check_batched_seeding,
]


def test_builtin_tasks_are_registered() -> None:
    """The four tasks of docs/design.md §1, in the order the CLI lists them."""
    assert NAMES[:4] == ["mario", "pmc", "pendulum", "hopper"]
    assert dict(ENV_IDS) == {name: task.env_id for name, task in TASKS.items()}


@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")
@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("check", CHECKS, ids=lambda c: c.__name__)
@pytest.mark.parametrize("name", NAMES)
def test_task_contract(name: str, check: object) -> None:
    """Every registered task passes every generic check."""
    check(name)  # type: ignore[operator]


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", NAMES)
def test_batched_and_gym_forms_agree(name: str, seed: int) -> None:
    """A short random rollout: both forms give the same transitions."""
    check_forms_agree(name, seed)


def test_unknown_env_name_raises() -> None:
    """An unknown task name is a user-facing error naming the allowed ones."""
    with pytest.raises(HtspgError, match="mario"):
        make_task("nope")


# --- a user's task, defined outside src/ ---------------------------------------------------


@dataclass(frozen=True)
class ToyWalkParams:
    """The parameters of :class:`ToyWalk`."""

    goal: float = 0.5
    """The walk succeeds once its position passes this; > 0."""

    def __post_init__(self) -> None:
        if float_field(self, "goal") <= 0:
            raise ValueError(f"goal {self.goal} must be > 0")


class ToyWalk(BatchedTask):
    """s' = s + a from s = 0; reward 1 and done once s' > goal."""

    name = "toy-walk"
    env_id = "htspg-test/ToyWalk-v0"
    entry_point = f"{__name__}:ToyWalkEnv"
    Params = ToyWalkParams
    params: ToyWalkParams
    state_dim = 1
    observation_low = (-5.0,)  # 30 steps of at most 0.1 from about 0
    observation_high = (5.0,)
    action_low = (-0.1,)
    action_high = (0.1,)
    max_episode_steps = 30
    event_reduce = {"goal": "any", "behind": "mean"}
    success_event = "goal"
    trap_event = "behind"
    trap_label = "behind rate"
    title = "Toy walk"
    success_label = "success rate (passed the goal)"
    config_extras = {"kind": "toy"}

    def initial_state(self, rng: np.random.Generator, n: int) -> Array:
        """A little noise, so that seeds differ."""
        return rng.uniform(-0.01, 0.01, size=(n, 1))

    def step(self, state: Array, action: Array) -> Transition:
        """Walk; pay 1 past the goal."""
        next_state = state + self.clip_action(action)
        goal = next_state[:, 0] > self.params.goal
        behind = (next_state[:, 0] < 0).astype(np.float64)
        reward = goal.astype(np.float64)
        return Transition(next_state, reward, goal, {"goal": reward, "behind": behind})


class ToyWalkEnv(BatchedTaskEnv):
    """Gymnasium face of :class:`ToyWalk`."""

    task_class = ToyWalk


@pytest.fixture
def toy() -> Iterator[type[BatchedTask]]:
    """ToyWalk registered for one test, then removed from the registry and Gymnasium's."""
    assert ToyWalk.name not in TASKS and ToyWalk.env_id not in gym.registry
    try:
        yield register_task(ToyWalk)
    finally:
        TASKS.pop(ToyWalk.name, None)
        gym.registry.pop(ToyWalk.env_id, None)


@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")
def test_register_task_adds_a_users_task(toy: type[BatchedTask]) -> None:
    """After `register_task`, the toy task is everywhere the built-in ones are, and passes the
    same checks."""
    assert toy is ToyWalk
    assert register_task(ToyWalk) is ToyWalk  # idempotent
    register_envs()
    assert TASKS["toy-walk"] is ToyWalk and ENV_IDS["toy-walk"] == ToyWalk.env_id
    assert canonical_env_name(ToyWalk.env_id) == "toy-walk"
    task = make_task(ToyWalk.env_id, goal=0.2)
    assert isinstance(task, ToyWalk) and task.config() == {"goal": 0.2, "kind": "toy"}
    env = gym.make(ToyWalk.env_id, goal=0.2)
    assert env.unwrapped.task.params == ToyWalkParams(goal=0.2)
    assert gym.registry[ToyWalk.env_id].max_episode_steps == 30
    for check in CHECKS:
        check("toy-walk")
    for seed in SEEDS:
        check_forms_agree("toy-walk", seed)
    env.reset(seed=0)
    for _ in range(30):  # walking backwards never reaches the goal: truncated at 30
        *_, terminated, truncated, _ = env.step(np.array([-0.1], dtype=np.float32))
    assert truncated and not terminated


def test_toy_registration_is_gone_after_its_test() -> None:
    """The fixture cleaned up: other tests see the built-in tasks only."""
    assert "toy-walk" not in TASKS and "toy-walk" not in ENV_IDS
    assert ToyWalk.env_id not in gym.registry
    with pytest.raises(HtspgError):
        make_task("toy-walk")


def test_register_task_refuses_clashes(toy: type[BatchedTask]) -> None:
    """Another class under a taken name or Gymnasium id is refused; the registry is unchanged."""
    before = dict(TASKS)
    same_name = type("SameName", (ToyWalk,), {"env_id": "htspg-test/Other-v0"})
    same_id = type("SameId", (ToyWalk,), {"name": "other"})
    for cls in (same_name, same_id):
        with pytest.raises(ValueError, match="clashes with ToyWalk"):
            register_task(cls)
    assert TASKS == before and "htspg-test/Other-v0" not in gym.registry


@pytest.mark.parametrize(
    ("attrs", "message"),
    [
        ({"success_event": "nope"}, "success_event 'nope' must be one of event_reduce"),
        ({"trap_event": "nope"}, "trap_event 'nope' must be one of event_reduce"),
        ({"trap_event": "goal"}, "trap_event 'goal' must be one of event_reduce other than"),
        ({"trap_label": ""}, "trap_event 'behind' needs a trap_label"),
        ({"trap_event": None}, "trap_label 'behind rate' without a trap_event"),
        ({"metrics": {"mean_return": "return"}}, "metrics \\['mean_return'\\] must be"),
        ({"title": ""}, "title must be a non-empty string"),
        ({"entry_point": "no_colon"}, "entry_point 'no_colon' must look like"),
        ({"event_reduce": {"goal": "max", "behind": "mean"}}, "must map to 'any', 'mean'"),
        ({"config_extras": {"goal": 1}}, "config_extras \\['goal'\\] repeat parameter names"),
        ({"quick_factor": 0.0}, "quick_factor 0.0 must lie in"),
    ],
)
def test_check_declaration_names_the_problem(attrs: dict[str, object], message: str) -> None:
    """A task declaring something inconsistent is refused at registration, with a reason."""
    bad = type("Bad", (ToyWalk,), {"name": "bad", "env_id": "htspg-test/Bad-v0", **attrs})
    with pytest.raises(ValueError, match=message):
        register_task(bad)
    assert "bad" not in TASKS and "htspg-test/Bad-v0" not in gym.registry


def test_params_must_be_a_frozen_dataclass() -> None:
    """Params that can change under a running task are refused."""

    @dataclass
    class Loose:
        goal: float = 0.5

    bad = type("Bad", (ToyWalk,), {"name": "bad", "env_id": "htspg-test/Bad-v0", "Params": Loose})
    with pytest.raises(ValueError, match="must be frozen"):
        bad.check_declaration()
