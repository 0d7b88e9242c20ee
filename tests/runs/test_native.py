"""Training runs: run folders, progress tables, seed independence, determinism, resuming."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from run_numbers import train_interrupted

from htspg.errors import HtspgError
from htspg.runs import folder
from htspg.runs.config import TrainConfig, make_config
from htspg.runs.files import load_checkpoint, save_checkpoint
from htspg.runs.train import train

SPEC_COLUMNS = [
    "iteration",
    "env_steps",
    "trajectories",
    "mean_return",
    "success_rate",
    "grad_norm",
    "wall_s",
]


def _config(**overrides: Any) -> TrainConfig:
    values: dict[str, Any] = {
        "iterations": 20,
        "batch_size": 4,
        "eval_every": 5,
        "eval_episodes": 2,
        "final_eval_episodes": 5,
        "sigma": 0.05,  # large enough that the coin is found now and then: non-trivial numbers
        "lr": 1e-4,
    }
    values.update(overrides)
    return make_config("mario", "htspg", "cauchy", **values)


def _seed_dir(out: Path, seed: int, env: str = "mario", name: str = "htspg-cauchy") -> Path:
    return out / env / name / f"seed_{seed}"


def _progress(folder: Path) -> tuple[list[str], list[dict[str, str]]]:
    """The header and the rows of progress.csv, as the exact strings written."""
    with open(folder / "progress.csv", newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames or []), list(reader)


def _without_wall(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in row.items() if k != "wall_s"} for row in rows]


def _summary(folder: Path) -> dict[str, Any]:
    return {
        k: v for k, v in json.loads((folder / "summary.json").read_text()).items() if k != "wall_s"
    }


def test_train_writes_a_folder_per_seed(tmp_path: Path) -> None:
    """OUT/<env>/<algo>-<policy>/seed_<k>/ holds config.json, progress.csv, summary.json and
    a loadable checkpoint.npz."""
    config = _config(seeds=(0, 3), iterations=6)
    train(config, tmp_path, progress=False)
    for seed in (0, 3):
        folder = _seed_dir(tmp_path, seed)
        for name in ("config.json", "progress.csv", "summary.json", "checkpoint.npz"):
            assert (folder / name).is_file(), name
        saved = json.loads((folder / "config.json").read_text())
        assert saved["seed"] == seed
        assert (saved["env"], saved["algo"], saved["policy"]) == ("mario", "htspg", "cauchy")
        assert saved["algo_params"]["lr"] == 1e-4 and saved["batch_size"] == 4
        assert saved["task"]["id"] == "htspg/Mario1D-v0"
        summary = json.loads((folder / "summary.json").read_text())
        assert summary["seed"] == seed and summary["iterations"] == 6
        assert len(summary["theta"]) == saved["num_params"] == 2
        arrays, meta = load_checkpoint(folder / "checkpoint.npz")
        assert meta["iteration"] == 6
        np.testing.assert_array_equal(arrays["state_theta"], summary["theta"])
    assert not list(tmp_path.glob("**/*.tmp"))


def test_progress_table_columns_and_rows(tmp_path: Path) -> None:
    """One row an iteration (plus iteration 0), the SPEC columns, env_steps strictly increasing,
    evaluations every eval_every iterations."""
    result = train(_config(iterations=12), tmp_path, progress=False)
    header, rows = _progress(_seed_dir(tmp_path, 0))
    for column in SPEC_COLUMNS + ["eval_mean_return", "eval_success_rate", "estimate_norm"]:
        assert column in header, column
    assert [int(r["iteration"]) for r in rows] == list(range(13))
    steps = [int(r["env_steps"]) for r in rows]
    assert steps[0] == 0 and all(b > a for a, b in zip(steps, steps[1:], strict=False))
    assert steps[-1] == result.summaries[0]["env_steps"]
    # HT-SPG simulates two batches of B = 4 trajectories an iteration.
    assert [int(r["trajectories"]) for r in rows] == [8 * k for k in range(13)]
    evaluated = [int(r["iteration"]) for r in rows if r["eval_success_rate"] != ""]
    assert evaluated == [0, 5, 10, 12]
    for r in rows[1:]:
        assert 0.0 <= float(r["success_rate"]) <= 1.0
        assert float(r["grad_norm"]) >= 0.0
    walls = [float(r["wall_s"]) for r in rows]
    assert walls == sorted(walls)


def test_env_steps_count_every_simulated_step(tmp_path: Path) -> None:
    """RPG's env_steps grow by its one batch; HT-SPG's by both of its batches."""
    train(_config(iterations=4, eval_every=4), tmp_path, progress=False)
    train(
        make_config(
            "mario",
            "rpg",
            "cauchy",
            iterations=4,
            batch_size=4,
            eval_every=4,
            eval_episodes=2,
            final_eval_episodes=2,
            sigma=0.05,
        ),
        tmp_path,
        progress=False,
    )
    _, rpg_rows = _progress(_seed_dir(tmp_path, 0, name="rpg-cauchy"))
    assert [int(r["trajectories"]) for r in rpg_rows] == [0, 4, 8, 12, 16]
    increments = np.diff([int(r["env_steps"]) for r in rpg_rows])
    # Mario trajectories run at most to the horizon; B = 4 of them per iteration.
    assert np.all(increments >= 4)


def test_seed_alone_equals_seed_in_a_group(tmp_path: Path) -> None:
    """Seed 1 trained alone writes the same progress and summary as inside seeds (0, 1, 2)."""
    train(_config(seeds=(0, 1, 2)), tmp_path / "group", progress=False)
    train(_config(seeds=(1,)), tmp_path / "alone", progress=False)
    group, alone = _seed_dir(tmp_path / "group", 1), _seed_dir(tmp_path / "alone", 1)
    assert _without_wall(_progress(group)[1]) == _without_wall(_progress(alone)[1])
    assert _summary(group) == _summary(alone)
    # ... and the seeds of the group really differ from one another.
    assert _progress(_seed_dir(tmp_path / "group", 0))[1][-1] != _progress(group)[1][-1]


def test_same_command_twice_is_identical(tmp_path: Path) -> None:
    """Two runs of one config into two folders agree in everything but wall time."""
    for name in ("a", "b"):
        train(_config(seeds=(0, 1)), tmp_path / name, progress=False)
    for seed in (0, 1):
        a, b = _seed_dir(tmp_path / "a", seed), _seed_dir(tmp_path / "b", seed)
        assert _without_wall(_progress(a)[1]) == _without_wall(_progress(b)[1])
        assert _summary(a) == _summary(b)


def test_finished_run_is_reused_not_retrained(tmp_path: Path) -> None:
    """Training a finished configuration again returns its summaries and leaves its files."""
    first = train(_config(iterations=5), tmp_path, progress=False)
    folder = _seed_dir(tmp_path, 0)
    before = (folder / "progress.csv").read_text()
    again = train(_config(iterations=5), tmp_path, progress=False)
    assert again.summaries == first.summaries
    assert (folder / "progress.csv").read_text() == before


def test_extending_a_finished_run_equals_an_uninterrupted_one(tmp_path: Path) -> None:
    """10 iterations (checkpoint every 5), then the same folder with 20, gives the 20-iteration
    run exactly: every progress row and the summary, wall time aside."""
    final = {"final_eval_episodes": 40}
    train(_config(iterations=20, checkpoint_every=5, **final), tmp_path / "whole", progress=False)
    train(_config(iterations=10, checkpoint_every=5, **final), tmp_path / "parts", progress=False)
    train(_config(iterations=20, checkpoint_every=5, **final), tmp_path / "parts", progress=False)
    whole, parts = _seed_dir(tmp_path / "whole", 0), _seed_dir(tmp_path / "parts", 0)
    assert _without_wall(_progress(parts)[1]) == _without_wall(_progress(whole)[1])
    assert _summary(parts) == _summary(whole)
    assert 0.0 < _summary(whole)["final_success_rate"] < 1.0  # the evaluation is informative


def test_interrupted_run_resumes_to_the_uninterrupted_result(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A run interrupted after its iteration-6 checkpoint resumes to the same result."""
    config = _config(seeds=(0, 1), checkpoint_every=3)
    train(config, tmp_path / "whole", progress=False)

    train_interrupted(monkeypatch, config, tmp_path / "parts")
    _, meta = load_checkpoint(_seed_dir(tmp_path / "parts", 0) / "checkpoint.npz")
    assert meta["iteration"] == 6
    assert not (_seed_dir(tmp_path / "parts", 0) / "summary.json").exists()
    train(config, tmp_path / "parts", progress=False)
    for seed in (0, 1):
        whole, parts = _seed_dir(tmp_path / "whole", seed), _seed_dir(tmp_path / "parts", seed)
        assert _without_wall(_progress(parts)[1]) == _without_wall(_progress(whole)[1])
        assert _summary(parts) == _summary(whole)


def test_the_fair_hopper_variants_combine_and_resume_exactly(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """HT-SPG on Sparse Hopper with every labelled variant at once — the converged BC warm
    start, observation normalization (its statistics started from the demonstrations),
    the baseline, Adam, a constant guidance weight, γ = 0.995 — runs, and, interrupted
    mid-run, resumes to the uninterrupted run's numbers: every variant's state is in the
    checkpoint."""
    from run_numbers import numbers_of_run

    config = make_config(
        "hopper", "htspg", "cauchy", seeds=(0, 1), iterations=6, batch_size=2, hidden=(8,),
        eval_every=3, eval_episodes=1, final_eval_episodes=1, checkpoint_every=2, sigma=0.1,
        lr=1e-4, gamma=0.995, bc_warm_start=True, bc_steps=40, bc_holdout=0.2, bc_patience=5,
        obs_norm=True, baseline=True, baseline_hidden=(8,), optimizer="adam", guidance=0.1,
        guidance_schedule="constant",
    )  # fmt: skip
    assert config.rollout_backend() == "numpy"
    train(config, tmp_path / "whole", progress=False)
    train_interrupted(monkeypatch, config, tmp_path / "parts", call=5)
    train(config, tmp_path / "parts", progress=False)
    for seed in (0, 1):
        whole = next((tmp_path / "whole").rglob(f"seed_{seed}"))
        parts = next((tmp_path / "parts").rglob(f"seed_{seed}"))
        assert numbers_of_run(parts) == numbers_of_run(whole)
        assert (parts / "bc.json").read_text() == (whole / "bc.json").read_text()
    arrays, _ = load_checkpoint(whole / "checkpoint.npz")
    assert {"state_baseline", "state_adam_m", "state_weight", "state_disc"} <= set(arrays)
    np.testing.assert_array_equal(arrays["state_weight"], 0.1)


def test_rpg_with_a_baseline_and_obs_norm_resumes_exactly(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """RPG's labelled variants (the baseline, obs_norm) keep their state in the checkpoint:
    interrupted and resumed, the run ends with the uninterrupted one's numbers."""
    from run_numbers import numbers_of_run

    config = make_config(
        "mario", "rpg", "cauchy", seeds=(0, 1), iterations=12, batch_size=4, eval_every=4,
        eval_episodes=2, final_eval_episodes=5, checkpoint_every=3, sigma=0.05, lr=1e-4,
        baseline=True, baseline_hidden=(8,), obs_norm=True,
    )  # fmt: skip
    train(config, tmp_path / "whole", progress=False)
    train_interrupted(monkeypatch, config, tmp_path / "parts")
    train(config, tmp_path / "parts", progress=False)
    for seed in (0, 1):
        whole, parts = (
            _seed_dir(tmp_path / d, seed, name="rpg-cauchy") for d in ("whole", "parts")
        )
        assert numbers_of_run(parts) == numbers_of_run(whole)


def test_corrupt_checkpoint_is_named_with_the_way_out(tmp_path: Path) -> None:
    """Garbage in checkpoint.npz raises an HtspgError naming the file and --restart."""
    train(_config(iterations=5, checkpoint_every=2), tmp_path, progress=False)
    ckpt = _seed_dir(tmp_path, 0) / "checkpoint.npz"
    ckpt.write_bytes(b"\x00not a zip file\xff" * 10)
    with pytest.raises(HtspgError) as info:
        train(_config(iterations=8), tmp_path, progress=False)
    assert str(ckpt) in str(info.value) and "--restart" in str(info.value)


def test_checkpoint_of_another_config_is_refused(tmp_path: Path) -> None:
    """Resuming with another step size raises an HtspgError naming lr and --restart."""
    train(_config(iterations=5), tmp_path, progress=False)
    with pytest.raises(HtspgError, match=r"differs in: algo_params.lr.*--restart"):
        train(_config(iterations=8, lr=3e-4), tmp_path, progress=False)


def test_a_run_from_before_the_compiled_rollout_resumes_on_the_numpy_path(tmp_path: Path) -> None:
    """A checkpoint and config.json without ``backend`` (htspg before the compiled rollout)
    were played by the numpy path: resuming them on the compiled path is refused with the way
    out, and ``--backend numpy`` resumes them to the numbers of an uninterrupted run."""
    train(_config(iterations=5, backend="numpy"), tmp_path, progress=False)
    for seed_dir in (tmp_path / "mario" / "htspg-cauchy").iterdir():
        ckpt = seed_dir / "checkpoint.npz"
        arrays, meta = load_checkpoint(ckpt)
        del meta["fingerprint"]["backend"], meta["format"]
        save_checkpoint(ckpt, arrays, meta)
        config = json.loads((seed_dir / "config.json").read_text())
        del config["backend"]
        (seed_dir / "config.json").write_text(json.dumps(config))
    with pytest.raises(HtspgError, match="played by the numpy rollout; resume it with --backend"):
        train(_config(iterations=8), tmp_path, progress=False)
    train(_config(iterations=8, backend="numpy"), tmp_path, progress=False)
    train(_config(iterations=8, backend="numpy"), tmp_path / "whole", progress=False)
    resumed, whole = _seed_dir(tmp_path, 0), _seed_dir(tmp_path / "whole", 0)
    assert _without_wall(_progress(resumed)[1]) == _without_wall(_progress(whole)[1])


def _as_written_before_the_fair_hopper_options(seed_dir: Path) -> None:
    """Strip a seed folder's checkpoint fingerprint and config.json of every field added
    since run folders existed (config.EARLIER_VALUES, EARLIER_ALGO_VALUES), as an older
    htspg wrote them."""
    from htspg.runs.config import EARLIER_ALGO_VALUES, EARLIER_VALUES

    ckpt = seed_dir / "checkpoint.npz"
    arrays, meta = load_checkpoint(ckpt)
    config = json.loads((seed_dir / "config.json").read_text())
    for values in (meta["fingerprint"], config):
        for key in EARLIER_VALUES:
            values.pop(key)
        for key in EARLIER_ALGO_VALUES:
            values["algo_params"].pop(key, None)
    save_checkpoint(ckpt, arrays, meta)
    (seed_dir / "config.json").write_text(json.dumps(config))


def test_a_run_from_before_the_later_options_resumes_identically(tmp_path: Path) -> None:
    """A checkpoint and config.json without the fields added later (the optimizer, the
    guidance schedule, the baseline, observation normalization, the converged BC; the
    backend played as numpy) resume under today's defaults to the numbers of an
    uninterrupted run, and the folder still reads as the same configuration."""
    train(_config(iterations=5, backend="numpy"), tmp_path, progress=False)
    seed_dir = _seed_dir(tmp_path, 0)
    _as_written_before_the_fair_hopper_options(seed_dir)
    assert folder.read_config(seed_dir).fingerprint() == _config(backend="numpy").fingerprint()
    train(_config(iterations=8, backend="numpy"), tmp_path, progress=False)
    train(_config(iterations=8, backend="numpy"), tmp_path / "whole", progress=False)
    resumed, whole = _seed_dir(tmp_path, 0), _seed_dir(tmp_path / "whole", 0)
    assert _without_wall(_progress(resumed)[1]) == _without_wall(_progress(whole)[1])
    assert _summary(resumed) == _summary(whole)
    with pytest.raises(HtspgError, match=r"differs in: algo_params.baseline\b"):
        train(_config(iterations=10, backend="numpy", baseline=True), tmp_path, progress=False)


def test_checkpoint_beyond_the_budget_is_refused(tmp_path: Path) -> None:
    """A checkpoint at iteration 6 cannot be 'resumed' with --iterations 4."""
    train(_config(iterations=6), tmp_path, progress=False)
    with pytest.raises(HtspgError, match="beyond --iterations 4"):
        train(_config(iterations=4), tmp_path, progress=False)


def test_restart_starts_over(tmp_path: Path) -> None:
    """restart=True ignores a corrupt or foreign checkpoint and reproduces a fresh run."""
    train(_config(iterations=5), tmp_path / "fresh", progress=False)
    train(_config(iterations=5, lr=3e-4), tmp_path / "other", progress=False)
    ckpt = _seed_dir(tmp_path / "other", 0) / "checkpoint.npz"
    ckpt.write_bytes(b"garbage")
    train(_config(iterations=5), tmp_path / "other", restart=True, progress=False)
    fresh, other = _seed_dir(tmp_path / "fresh", 0), _seed_dir(tmp_path / "other", 0)
    assert _without_wall(_progress(other)[1]) == _without_wall(_progress(fresh)[1])
    assert _summary(other) == _summary(fresh)


def test_unwritable_output_folder_is_an_htspg_error(tmp_path: Path) -> None:
    """An --out under a regular file raises an HtspgError naming the folder."""
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(HtspgError, match="not writable"):
        train(_config(iterations=2), blocker / "runs", progress=False)


def test_run_result_json(tmp_path: Path) -> None:
    """to_json holds env, algo, policy, the summed env_steps, wall_s and per-seed finals."""
    result = train(_config(seeds=(0, 2), iterations=4), tmp_path, progress=False)
    obj = json.loads(json.dumps(result.to_json()))
    assert (obj["env"], obj["algo"], obj["policy"]) == ("mario", "htspg", "cauchy")
    assert [s["seed"] for s in obj["seeds"]] == [0, 2]
    assert obj["env_steps"] == sum(s["env_steps"] for s in obj["seeds"]) > 0
    for s in obj["seeds"]:
        _, rows = _progress(_seed_dir(tmp_path, s["seed"]))
        assert s["env_steps"] == int(rows[-1]["env_steps"])
        assert 0.0 <= s["final_success_rate"] <= 1.0
        assert isinstance(s["final_mean_return"], float)
    assert obj["wall_s"] > 0 and obj["config"]["seeds"] == [0, 2]


def test_write_check_of_parallel_jobs_into_one_folder_never_collides(tmp_path: Path) -> None:
    """Jobs of a sweep check the shared output folder at the same time; none may see the
    others' probe file vanish (a fixed probe name made one job fail with ENOENT)."""
    import threading

    errors: list[HtspgError] = []

    def check() -> None:
        try:
            for _ in range(300):
                folder.check_writable(tmp_path)
        except HtspgError as exc:
            errors.append(exc)

    threads = [threading.Thread(target=check) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert list(tmp_path.iterdir()) == []  # no probe left behind
