"""Grids: expansion into jobs, the JSON form, and skipping finished jobs."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from htspg.engine.executors import InProcessExecutor
from htspg.engine.grid import Grid, Job, format_seeds, point_tag, split_jobs
from htspg.errors import HtspgError
from htspg.runs.files import read_json

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "grid_small.json"
TINY = {
    "iterations": 3,
    "batch_size": 4,
    "eval_every": 2,
    "eval_episodes": 2,
    "final_eval_episodes": 3,
}


def _grid(**kw: object) -> Grid:
    base: dict = {
        "envs": ["mario", "pmc"],
        "algos": ["htspg", "rpg"],
        "policies": ["cauchy"],
        "seeds": "0-3",
        "common": TINY,
    }
    base.update(kw)
    return Grid.from_dict(base)


def test_expansion_order_and_seed_chunks(tmp_path: Path) -> None:
    jobs = _grid(seeds_per_job=3).expand(tmp_path)
    assert [(j.config.env, j.config.algo, j.config.seeds) for j in jobs] == [
        ("mario", "htspg", (0, 1, 2)),
        ("mario", "htspg", (3,)),
        ("mario", "rpg", (0, 1, 2)),
        ("mario", "rpg", (3,)),
        ("pmc", "htspg", (0, 1, 2)),
        ("pmc", "htspg", (3,)),
        ("pmc", "rpg", (0, 1, 2)),
        ("pmc", "rpg", (3,)),
    ]
    assert all(j.out == tmp_path and j.config.iterations == 3 for j in jobs)
    assert jobs[1].label == "mario htspg-cauchy seeds 3"
    assert jobs[0].seed_dirs()[2] == tmp_path / "mario" / "htspg-cauchy" / "seed_2"
    # the task defaults still apply beneath the grid's values
    assert jobs[4].config.sigma == 0.5 and jobs[0].config.sigma == 0.01


def test_default_is_one_job_per_configuration_and_expansion_is_repeatable(tmp_path: Path) -> None:
    grid = _grid()
    jobs = grid.expand(tmp_path)
    assert len(jobs) == 4 and all(j.config.seeds == (0, 1, 2, 3) for j in jobs)
    assert grid.expand(tmp_path) == jobs
    assert len(_grid(seeds_per_job=1).expand(tmp_path)) == 16


def test_hyperparameter_product_gets_one_folder_per_point(tmp_path: Path) -> None:
    grid = _grid(
        envs="mario",
        algos="htspg",
        hyperparameters={"lr": [1e-5, 2e-5], "beta": [0.2, 0.5]},
        common={**TINY, "lr": 3e-5},
    )
    jobs = grid.expand(tmp_path)
    assert [(j.config.get("lr"), j.config.get("beta")) for j in jobs] == [
        (1e-5, 0.2),
        (1e-5, 0.5),
        (2e-5, 0.2),
        (2e-5, 0.5),
    ]
    assert all(j.out == tmp_path for j in jobs)
    assert jobs[0].config.tag == "lr=1e-05_beta=0.2"
    assert jobs[0].label == "mario htspg-cauchy-lr=1e-05_beta=0.2 seeds 0-3"
    assert (
        jobs[0].seed_dirs()[0] == tmp_path / "mario" / "htspg-cauchy-lr=1e-05_beta=0.2" / "seed_0"
    )
    assert len({j.seed_dirs()[0] for j in jobs}) == 4
    # a common tag prefixes the points' own
    tagged = _grid(hyperparameters={"lr": [1e-5, 2e-5]}, common={**TINY, "tag": "v2"})
    assert tagged.expand(tmp_path)[1].config.tag == "v2-lr=2e-05"


def test_tagged_points_and_collisions(tmp_path: Path) -> None:
    jobs = _grid(hyperparameters=[{"tag": "ablation", "independent_batches": True}]).expand(
        tmp_path
    )
    assert jobs[0].config.tag == "ablation" and jobs[0].config.get("independent_batches")
    assert jobs[0].seed_dirs()[0].parent.name == "htspg-cauchy-ablation"
    with pytest.raises(HtspgError, match="both write"):
        _grid(hyperparameters=[{"tag": "x", "lr": 1e-5}, {"tag": "x", "lr": 2e-5}]).expand(tmp_path)
    with pytest.raises(HtspgError, match="may hold only"):
        _grid(hyperparameters=[{"tag": "a b"}]).expand(tmp_path)
    assert point_tag({"hidden": [32, 32], "location": "mlp"}) == "hidden=32x32_location=mlp"
    assert point_tag({"sigma": "0.5 (wide)"}) == "sigma=0.5__wide_"


def test_json_round_trip_and_example_file(tmp_path: Path) -> None:
    grid = _grid(hyperparameters=[{"lr": 1e-5}, {"lr": 2e-5}], seeds_per_job=2)
    path = tmp_path / "grid.json"
    path.write_text(json.dumps(grid.to_dict()))
    assert Grid.from_json(path) == grid
    example = Grid.from_json(EXAMPLE)
    assert example.name == "small" and len(example.expand(tmp_path)) > 1


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"algoz": ["rpg"]}, "unknown grid keys"),
        ({"envs": []}, "'envs' must be a name or a non-empty list"),
        ({"seeds": "3-1"}, "empty"),
        ({"seeds": [0, 0]}, "twice"),
        ({"seeds_per_job": 0}, "seeds_per_job"),
        ({"common": {"seeds": [1]}}, "must not set seeds"),
        ({"hyperparameters": {"lr": []}}, "empty list"),
        ({"hyperparameters": []}, "non-empty list"),
    ],
)
def test_bad_grids_are_named(change: dict, message: str) -> None:
    with pytest.raises(HtspgError, match=message):
        _grid(**change)


def test_bad_values_fail_at_expansion_naming_the_configuration(tmp_path: Path) -> None:
    with pytest.raises(HtspgError, match=r"pmc rpg-cauchy.*gamma=1\.5"):
        _grid(algos=["rpg"], common={**TINY, "gamma": 1.5}, envs=["pmc"]).expand(tmp_path)
    with pytest.raises(HtspgError, match="unknown config keys"):
        _grid(common={"learning_rate": 1.0}).expand(tmp_path)
    with pytest.raises(HtspgError, match="unknown policy family"):
        _grid(policies=["cauchyy"]).expand(tmp_path)
    missing = tmp_path / "missing.json"
    with pytest.raises(HtspgError, match="missing.json"):
        Grid.from_json(missing)


def test_format_seeds_inverts_parse() -> None:
    assert format_seeds((0, 1, 2, 5, 7, 8)) == "0-2,5,7-8"
    assert format_seeds((4,)) == "4"


def test_finished_jobs_are_skipped_and_changed_ones_are_not(tmp_path: Path) -> None:
    grid = _grid(envs="mario", algos="rpg", seeds="0-1", seeds_per_job=1)
    jobs = grid.expand(tmp_path)
    assert not any(j.finished() for j in jobs)
    first = InProcessExecutor().run(jobs[:1], progress=False)
    assert [r.status for r in first] == ["done"]
    assert jobs[0].finished() and not jobs[1].finished()
    again = InProcessExecutor().run(jobs, progress=False)
    assert [r.status for r in again] == ["skipped", "done"]
    assert again[0].result["seeds"] == first[0].result["seeds"]
    assert again[0].result["env_steps"] == first[0].result["env_steps"]
    # a longer budget resumes the same folders instead of skipping them
    longer = [Job(replace(j.config, iterations=4), j.out) for j in jobs]
    assert not any(j.finished() for j in longer)
    # another configuration is not taken for finished; the runner names the clash
    other = Job(replace(jobs[0].config, algo_params={"lr": 5e-5}), tmp_path)
    assert not other.finished()
    (result,) = InProcessExecutor().run([other], progress=False)
    assert result.status == "failed" and "different configuration" in (result.error or "")
    assert read_json(jobs[0].seed_dirs()[0] / "summary.json")["iterations"] == 3


def test_a_corrupt_summary_is_not_taken_for_finished(tmp_path: Path) -> None:
    (job,) = split_jobs(_grid(envs="mario", algos="rpg", seeds="0").expand()[0].config, tmp_path)
    InProcessExecutor().run([job], progress=False)
    (job.seed_dirs()[0] / "summary.json").write_text("{not json")
    assert not job.finished()
