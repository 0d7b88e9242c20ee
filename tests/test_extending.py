"""The recipes of docs/extending.md, run as written: a policy family, a task, an algorithm and
a figure added from this file alone (nothing in src/ touched), each trained end to end by
``htspg train`` (the figure by ``htspg reproduce``).

Each registration is made by a fixture and removed after its test (from htspg's registry and,
for the task, from Gymnasium's), so every other test sees the built-in ones only. The last
test checks that the page's ``python`` blocks are this file's code, so the page stays accurate.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import re
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pytest
import scipy.stats
import torch
from torch.distributions import Distribution, constraints

from htspg import distributions
from htspg.algorithms import ALGORITHMS, register_algorithm
from htspg.algorithms.base import Algorithm, Array, IterationStats, Sampler, State, norms
from htspg.cli import main
from htspg.distributions import Family, family_names, make_family, register_family
from htspg.envs import TASKS, BatchedTask, BatchedTaskEnv, Transition, register_task
from htspg.envs.base import float_field
from htspg.figures import catalog
from htspg.figures.catalog import register_figure
from htspg.figures.figure import Entry, Figure, StepBudget
from htspg.figures.reproduce import task_panel
from htspg.params import check_positive

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "extending.md"
#: a few iterations of a couple of trajectories: the whole pipeline, in seconds
TINY = [
    "--iterations",
    "4",
    "--batch-size",
    "4",
    "--eval-every",
    "2",
    "--eval-episodes",
    "2",
    "--final-eval-episodes",
    "5",
]


# --- recipe 1: a policy family with a shape parameter ---------------------------------------


class JohnsonSU(Distribution):
    """Johnson's S_U distribution, symmetric (γ = 0): x = μ + σ sinh(z / δ), z ~ N(0, 1)."""

    arg_constraints = {"loc": constraints.real, "scale": constraints.positive}
    support = constraints.real
    has_rsample = True

    def __init__(self, loc: torch.Tensor, scale: torch.Tensor, delta: float) -> None:
        self.loc, self.scale = torch.broadcast_tensors(torch.as_tensor(loc), torch.as_tensor(scale))
        self.delta = delta
        super().__init__(self.loc.shape)

    def rsample(self, sample_shape: torch.Size = torch.Size()) -> torch.Tensor:  # noqa: B008
        """``μ + σ sinh(z / δ)``."""
        z = torch.randn(self._extended_shape(sample_shape), dtype=self.loc.dtype)
        return self.loc + self.scale * torch.sinh(z / self.delta)

    def log_prob(self, value: torch.Tensor) -> torch.Tensor:
        """``log(δ / √(2π)) − ½ log(1 + u²) − ½ (δ asinh u)² − log σ``, u = (x − μ) / σ."""
        u = (value - self.loc) / self.scale
        return (
            math.log(self.delta / math.sqrt(2.0 * math.pi))
            - 0.5 * torch.log1p(u * u)
            - 0.5 * (self.delta * torch.asinh(u)) ** 2
            - torch.log(self.scale)
        )


def johnson_su(delta: float = 1.0) -> Family:
    """Johnson's S_U, symmetric; log-normal-like tails, heavier than any exponential.

    Args:
        delta: Johnson S_U tail weight δ > 0 (smaller: heavier tails)
    """
    check_positive("delta", delta)
    return Family(
        name="johnson-su",
        distribution=lambda loc, scale: JohnsonSU(loc, scale, delta),
        standard_noise=lambda rng, shape: np.sinh(rng.standard_normal(shape) / delta),
        scipy_name="johnsonsu",
        scipy_args=(0.0, delta),
        params={"delta": delta},
        heavy_tailed=True,
        closed_form_entropy=False,
    )


# --- recipe 2: a task -----------------------------------------------------------------------


@dataclass(frozen=True)
class ToyReachParams:
    """The parameters of :class:`ToyReach`."""

    goal: float = 0.3
    """where the reward is, > 0: the walk from 0 pays 1 once it passes this"""

    def __post_init__(self) -> None:
        if float_field(self, "goal") <= 0:
            raise ValueError(f"ToyReach goal {self.goal} must be > 0")


class ToyReach(BatchedTask):
    """s ∈ [-1, 1] from s = 0, a ∈ [-0.1, 0.1]; s' = s + a; reward 1 and done once s' > goal."""

    name = "toy-reach"
    env_id = "htspg-docs/ToyReach-v0"
    entry_point = f"{__name__}:ToyReachEnv"  # where gymnasium.make finds the face below
    Params = ToyReachParams
    params: ToyReachParams
    state_dim = 1
    observation_low = (-1.0,)
    observation_high = (1.0,)
    action_low = (-0.1,)
    action_high = (0.1,)
    max_episode_steps = 50
    event_reduce = {"reached": "any"}
    success_event = "reached"
    title = "Toy reach"
    success_label = "success rate (goal reached)"
    budget = 20_000
    defaults = {"sigma": 0.05, "batch_size": 8, "lr": 1e-4}

    def initial_state(self, rng: np.random.Generator, n: int) -> Array:
        """Every episode starts at 0."""
        return np.zeros((n, 1))

    def step(self, state: Array, action: Array) -> Transition:
        """Move by the clipped action within [-1, 1]; pay 1 past the goal."""
        next_state = np.clip(state + self.clip_action(action), -1.0, 1.0)
        reached = next_state[:, 0] > self.params.goal
        reward = reached.astype(np.float64)
        return Transition(next_state, reward, reached, {"reached": reward})


class ToyReachEnv(BatchedTaskEnv):
    """Gymnasium face of :class:`ToyReach`: ``gymnasium.make("htspg-docs/ToyReach-v0")``."""

    task_class = ToyReach


# --- recipe 3: an algorithm with one hyperparameter -----------------------------------------


@dataclass
class ClippedRPG(Algorithm):
    """RPG whose step follows the gradient estimate scaled down to norm at most ``max_norm``."""

    lr: float = 1e-5
    """step size η"""
    max_norm: float = 1.0
    """the largest norm of a step's gradient estimate; a longer one is scaled down to it"""

    name: ClassVar[str] = "clipped-rpg"

    def __post_init__(self) -> None:
        check_positive("lr", self.lr)
        check_positive("max_norm", self.max_norm)

    def initial_state(self, theta0: Array) -> State:
        """Only θ."""
        return {"theta": theta0.copy()}

    def iterate(self, state: State, sampler: Sampler) -> tuple[State, IterationStats]:
        """One batch at θ_k, one step along its clipped gradient estimate."""
        est = sampler.estimate(state["theta"], sampler.draw())
        shrink = self.max_norm / np.maximum(norms(est.grad), self.max_norm)  # per seed, ≤ 1
        step = est.grad * shrink[:, None]
        stats = IterationStats(
            env_steps=est.batch.steps_per_seed(),
            trajectories=np.full(len(step), sampler.batch_size),
            batch=est.batch,
            estimate_norm=norms(est.grad),
            direction_norm=norms(step),
        )
        return {"theta": state["theta"] + self.lr * step}, stats


# --- recipe 4: a figure ----------------------------------------------------------------------


MARIO_SHORT = Figure(
    "mario-short",
    "1D Mario at a hundredth of the budget: HT-SPG (Cauchy) against RPG (Gaussian)",
    (Entry("mario", "htspg", "cauchy"), Entry("mario", "rpg", "gaussian")),
    comparisons=(("mario/htspg-cauchy", "mario/rpg-gaussian"),),
    budget=StepBudget(factor=0.01),
    tuning=None,
    tuned_from="sparse-1d",
)


# --- fixtures: each registration lasts one test ---------------------------------------------


@pytest.fixture
def family() -> Iterator[str]:
    """The ``johnson-su`` family registered for one test, then removed."""
    assert "johnson-su" not in family_names()
    try:
        register_family("johnson-su")(johnson_su)
        yield "johnson-su"
    finally:
        # htspg has no unregister (a real extension stays registered): pop the private
        # registry, since other tests expect exactly the built-in families
        distributions._FAMILIES.pop("johnson-su", None)


@pytest.fixture
def task() -> Iterator[type[BatchedTask]]:
    """:class:`ToyReach` registered for one test, then removed from htspg and Gymnasium."""
    assert ToyReach.name not in TASKS and ToyReach.env_id not in gym.registry
    try:
        register_task(ToyReach)
        yield ToyReach
    finally:
        TASKS.pop(ToyReach.name, None)
        gym.registry.pop(ToyReach.env_id, None)


@pytest.fixture
def algorithm() -> Iterator[str]:
    """:class:`ClippedRPG` registered for one test, then removed."""
    assert ClippedRPG.name not in ALGORITHMS
    try:
        register_algorithm(ClippedRPG)
        yield ClippedRPG.name
    finally:
        ALGORITHMS.pop(ClippedRPG.name, None)


@pytest.fixture
def figure() -> Iterator[str]:
    """:data:`MARIO_SHORT` registered for one test, then removed."""
    assert MARIO_SHORT.name not in catalog.figures()
    try:
        register_figure(MARIO_SHORT)
        yield MARIO_SHORT.name
    finally:
        catalog.REGISTERED.pop(MARIO_SHORT.name, None)


# --- helpers --------------------------------------------------------------------------------


def _run(argv: list[str]) -> int:
    """``main(argv)``, with argparse's SystemExit turned into its exit status."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def _numbers(obj: Any) -> Iterator[float]:
    """Every number (bools aside) anywhere in a JSON value."""
    if isinstance(obj, dict):
        for value in obj.values():
            yield from _numbers(value)
    elif isinstance(obj, list):
        for value in obj:
            yield from _numbers(value)
    elif isinstance(obj, int | float) and not isinstance(obj, bool):
        yield float(obj)


def _train(capsys: pytest.CaptureFixture[str], out: Path, *flags: str) -> dict[str, Any]:
    """``htspg train FLAGS --out OUT --json`` in-process: status 0, one JSON object on stdout
    whose numbers are all finite."""
    assert main(["train", *flags, "--out", str(out), "--json"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1
    result: dict[str, Any] = json.loads(lines[0])
    assert result["env_steps"] > 0
    assert all(math.isfinite(x) for x in _numbers(result))
    return result


def _run_folder(folder: Path) -> tuple[dict[str, Any], list[dict[str, str]]]:
    """A seed folder's config.json and progress.csv rows, after checking that config.json,
    progress.csv and summary.json exist and that every number in them is finite."""
    config = json.loads((folder / "config.json").read_text())
    with (folder / "progress.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    summary = json.loads((folder / "summary.json").read_text())
    assert rows and summary["final_eval_episodes"] == 5
    cells = [float(cell) for row in rows for cell in row.values() if cell != ""]
    assert all(math.isfinite(x) for x in [*cells, *_numbers(config), *_numbers(summary)])
    return config, rows


def _one_error_line(capsys: pytest.CaptureFixture[str], argv: list[str], *parts: str) -> None:
    """``argv`` exits with status 2 and a single stderr line holding every one of ``parts``."""
    capsys.readouterr()
    assert _run(argv) == 2
    out, err = capsys.readouterr()
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    for part in parts:
        assert part in lines[0]


def _train_help(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> str:
    """``htspg train --help`` on one long line per flag (no wrapping), spaces normalized."""
    monkeypatch.setenv("COLUMNS", "1000")
    capsys.readouterr()
    assert _run(["train", "--help"]) == 0
    return " ".join(capsys.readouterr().out.split())


# --- recipe 1 -------------------------------------------------------------------------------


def test_family_matches_scipy(family: str) -> None:
    """log_prob equals scipy's johnsonsu logpdf, tails included; both samplers pass a KS test
    against it (the checks tests/test_distributions.py makes of every built-in family)."""
    fam = make_family(family, delta=0.7)
    loc, scale = 0.5, 2.0
    x = loc + scale * np.array([-1e3, -20.0, -1.0, 0.0, 0.3, 4.0, 1e3])
    dist = fam.distribution(torch.tensor(loc, dtype=torch.float64), torch.tensor(scale))
    ours = dist.log_prob(torch.tensor(x, dtype=torch.float64)).numpy()
    np.testing.assert_allclose(ours, fam.scipy(loc, scale).logpdf(x), rtol=1e-9)
    eps = fam.standard_noise(np.random.default_rng(0), (4000,))
    assert scipy.stats.kstest(loc + scale * eps, fam.scipy(loc, scale).cdf).pvalue > 1e-3
    assert scipy.stats.kstest(1.3 * eps, fam.scipy().cdf).pvalue < 1e-3  # the test has power
    torch.manual_seed(0)
    samples = dist.sample((4000,)).numpy()
    assert scipy.stats.kstest(samples, fam.scipy(loc, scale).cdf).pvalue > 1e-3


def test_family_trains_from_the_command_line(
    family: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``--policy johnson-su --delta 0.8`` trains on mario; the flag, its help, its check and
    its config.json key come from the factory alone."""
    result = _train(capsys, tmp_path, "--env", "mario", "--policy", family, "--delta", "0.8", *TINY)
    assert result["policy"] == family and result["config"]["family_params"] == {"delta": 0.8}
    config, _ = _run_folder(tmp_path / "mario" / f"htspg-{family}" / "seed_0")
    assert config["policy"] == family and config["family_params"] == {"delta": 0.8}
    args = ["train", "--policy", family, "--delta", "0", "--out", str(tmp_path / "bad")]
    _one_error_line(capsys, args, "delta=0.0 must be a finite number > 0")
    assert not (tmp_path / "bad").exists()
    help_text = _train_help(capsys, monkeypatch)
    assert "--delta X [johnson-su] Johnson S_U tail weight δ > 0 (smaller: heavier tails)" in (
        help_text
    )


# --- recipe 2 -------------------------------------------------------------------------------


def _registry_checks() -> ModuleType:
    """tests/envs/test_registry.py, whose checks every task must pass, loaded by its path
    (tests/ is not a package)."""
    name = "_htspg_registry_checks"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, ROOT / "tests/envs/test_registry.py")
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")
@pytest.mark.filterwarnings("ignore::UserWarning")
def test_task_passes_the_registry_checks(task: type[BatchedTask]) -> None:
    """The toy task meets the contract every built-in task meets, Gymnasium's env checker
    included (its entry point imports)."""
    checks = _registry_checks()
    for check in checks.CHECKS:
        check(task.name)
    for seed in checks.SEEDS:
        checks.check_forms_agree(task.name, seed)
    env = gym.make(task.env_id, goal=0.15)
    assert env.unwrapped.task.params == ToyReachParams(goal=0.15)
    env.close()


def test_task_trains_from_the_command_line(
    task: type[BatchedTask], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--env toy-reach --algo rpg`` trains; the task's defaults fill what is not given, its
    parameters go to config.json, and figures ask it for title, label and budget."""
    flags = ["--env", task.name, "--algo", "rpg", "--policy", "cauchy", "--sigma", "0.1", *TINY]
    result = _train(capsys, tmp_path, *flags)
    assert result["env"] == task.name
    config, rows = _run_folder(tmp_path / task.name / "rpg-cauchy" / "seed_0")
    assert config["task"] == {"id": task.env_id, "goal": 0.3}
    assert config["sigma"] == 0.1  # the flag wins over the task's default 0.05
    # the task's default step size; RPG's labelled variant (the baseline) off
    assert config["algo_params"] == {"lr": 1e-4, "baseline": False, "baseline_hidden": [64, 64]}
    assert {"eval_success_rate", "success_rate"} <= set(rows[0])
    assert main(["list"]) == 0
    assert f"{task.name:<22} {task.env_id}" in capsys.readouterr().out
    panel = task_panel(task.name, task.name, [])
    assert (panel.title, panel.success_label) == ("Toy reach", "success rate (goal reached)")
    assert StepBudget().task_values(task.name, "quick")["max_env_steps"] == 5_000


# --- recipe 3 -------------------------------------------------------------------------------


def test_algorithm_trains_from_the_command_line(
    algorithm: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``--algo clipped-rpg --max-norm 1.0`` trains two seeds on mario and every step it takes
    has norm at most 1; the flag, help, check, config.json key and checkpoint fingerprint
    come from the dataclass field alone."""
    flags = ["--env", "mario", "--algo", algorithm, "--max-norm", "1.0", "--seeds", "0-1"]
    flags += ["--sigma", "0.05", *TINY]  # σ at which a few trajectories reach the coin
    result = _train(capsys, tmp_path, *flags)
    assert result["config"]["algo_params"] == {"lr": 1e-5, "max_norm": 1.0}
    for seed in (0, 1):
        config, rows = _run_folder(tmp_path / "mario" / f"{algorithm}-cauchy" / f"seed_{seed}")
        assert config["algo"] == algorithm
        assert config["algo_params"] == {"lr": 1e-5, "max_norm": 1.0}
        steps = rows[1:]  # row 0 is the initial policy's evaluation, before any step
        assert all(float(row["grad_norm"]) <= 1.0 + 1e-9 for row in steps)
        assert max(float(row["estimate_norm"]) for row in steps) > 1.0  # clipping did act
    # another max_norm is another run: its checkpoint does not resume
    again = [*flags[:5], "2.0", *flags[6:], "--out", str(tmp_path)]
    _one_error_line(capsys, ["train", *again], "differs in: algo_params.max_norm")
    bad = ["train", "--algo", algorithm, "--max-norm", "-1", "--out", str(tmp_path / "bad")]
    _one_error_line(capsys, bad, "max_norm=-1.0 must be a finite number > 0")
    assert not (tmp_path / "bad").exists()
    help_text = _train_help(capsys, monkeypatch)
    doc = "the largest norm of a step's gradient estimate; a longer one is scaled down to it"
    assert f"--max-norm X [{algorithm}] {doc} (default 1.0)" in help_text


# --- recipe 4 -------------------------------------------------------------------------------


def test_figure_reproduces_from_the_command_line(
    figure: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``htspg reproduce mario-short --quick --seeds 2`` trains both curves at a quarter of
    the figure's 10⁴ steps with sparse-1d's tuned values, then writes the PNG, the table with
    its comparison and results.json; ``htspg list`` and ``reproduce --help`` name it."""
    out = tmp_path / figure
    assert main(["reproduce", figure, "--quick", "--seeds", "2", "--out", str(tmp_path)]) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["description"].endswith("(quick: a quarter of the step budget)")
    tuned = json.loads((ROOT / "src/htspg/data/tuned/sparse-1d.json").read_text())["entries"]
    keys = ["mario/htspg-cauchy", "mario/rpg-gaussian"]
    for entry, key in zip(results["entries"], keys, strict=True):
        assert entry["config"]["max_env_steps"] == 2_500 and entry["config"]["seeds"] == [0, 1]
        assert entry["config"]["algo_params"]["lr"] == tuned[key]["chosen"]["lr"]
    pairs = results["comparisons"]["pairs"]
    assert [(p["key"], p["versus"]) for p in pairs] == list(MARIO_SHORT.comparisons)
    assert (out / f"{figure}.png").stat().st_size > 0
    assert "HT-SPG (Cauchy)" in (out / f"{figure}.md").read_text()
    capsys.readouterr()
    assert main(["list"]) == 0
    assert f"{figure:<22} {MARIO_SHORT.description}" in capsys.readouterr().out
    monkeypatch.setenv("COLUMNS", "1000")
    assert _run(["reproduce", "--help"]) == 0
    assert f", {figure} or all (" in capsys.readouterr().out


def test_registrations_are_gone_after_their_tests() -> None:
    """The fixtures cleaned up: htspg and Gymnasium hold the built-in entries only."""
    assert "johnson-su" not in family_names()
    assert ToyReach.name not in TASKS and ToyReach.env_id not in gym.registry
    assert ClippedRPG.name not in ALGORITHMS
    assert MARIO_SHORT.name not in catalog.figures()


# --- the page -------------------------------------------------------------------------------


def _python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", DOCS.read_text(), re.S)


def test_docs_python_blocks_are_this_files_code() -> None:
    """Every ``python`` block of docs/extending.md is code of this file: its imports import,
    and the rest appears here verbatim."""
    blocks = _python_blocks()
    assert len(blocks) >= 8
    source = Path(__file__).read_text()
    for block in blocks:
        lines = block.splitlines()
        imports = [line for line in lines if re.match(r"(import|from) \S", line)]
        exec("\n".join(imports), {})  # the page's own import lines: they must import
        body = "\n".join(line for line in lines if line not in imports).strip("\n")
        assert body and body in source, body
