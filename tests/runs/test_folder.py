"""Run folders: one module writes and reads them for every trainer and reader."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from htspg.cli import main
from htspg.errors import HtspgError
from htspg.runs import folder as runfolder
from htspg.runs.config import make_config
from htspg.runs.train import train
from htspg.versions import package_versions

#: a config.json written by htspg 0.1 (flat: every algorithm's hyperparameters at the top)
FLAT = Path(__file__).with_name("flat_config_0.1.json")
TINY = dict(iterations=3, batch_size=2, eval_every=3, eval_episodes=2, final_eval_episodes=2)


def test_a_flat_config_of_htspg_0_1_reads_as_the_nested_one() -> None:
    """The old flat file keeps what its algorithm and family take, nested."""
    config = runfolder.config_from_json(json.loads(FLAT.read_text()))
    assert (config.env, config.algo, config.policy, config.seeds) == (
        "pmc",
        "storm-pg",
        "gaussian",
        (0,),
    )
    assert config.algo_params == {
        "lr": 6.666666666666667e-06,
        "alpha": 0.9,
        "initial_batch_size": 0,
        "horizon": 0,
        "weight_clip": 0.0,
    }
    assert config.max_env_steps == 250000 and config.eval_every_steps == 6250


def test_an_old_run_folder_is_evaluated_and_plotted(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`evaluate` and `plot` read a folder whose config.json is 0.1's flat one."""
    new = train(make_config("pmc", "storm-pg", "gaussian", **TINY), tmp_path, progress=False)
    seed_dir = runfolder.run_dir(tmp_path, "pmc", "storm-pg", "gaussian", 0)
    flat = json.loads(FLAT.read_text())
    flat.update(iterations=3, batch_size=2, max_env_steps=0, eval_every_steps=0, lr=1e-5)
    (seed_dir / "config.json").write_text(json.dumps(flat))
    assert main(["evaluate", str(seed_dir), "--episodes", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert np.isfinite(out["seeds"][0]["mean_return"]) and new.summaries
    assert main(["plot", str(tmp_path), "--out", str(tmp_path / "c.png")]) == 0
    assert (tmp_path / "c.png").stat().st_size > 0


def test_an_old_checkpoint_names_the_way_out(tmp_path: Path) -> None:
    """Resuming a checkpoint whose fingerprint is 0.1's flat one is refused with --restart
    named; --restart then trains."""
    config = make_config("mario", "rpg", "gaussian", **TINY)
    train(config, tmp_path, progress=False)
    folder = runfolder.run_dir(tmp_path, "mario", "rpg", "gaussian", 0)
    (folder / "summary.json").unlink()
    from htspg.runs.files import load_checkpoint, save_checkpoint

    arrays, meta = load_checkpoint(folder / "checkpoint.npz")
    meta["fingerprint"] = {k: v for k, v in meta["fingerprint"].items() if k != "algo_params"}
    meta["fingerprint"]["lr"] = 1e-5
    save_checkpoint(
        folder / "checkpoint.npz", arrays, {k: v for k, v in meta.items() if k != "format"}
    )
    with pytest.raises(HtspgError, match="htspg 0.1.*--restart"):
        train(config, tmp_path, progress=False)
    assert train(config, tmp_path, restart=True, progress=False).summaries[0]["iterations"] == 3


def test_finished_summary_needs_this_config_and_budget(tmp_path: Path) -> None:
    """A summary counts as finished for the config that wrote it at its budget only."""
    config = make_config("mario", "rpg", "gaussian", **TINY)
    train(config, tmp_path, progress=False)
    folder = runfolder.run_dir(tmp_path, "mario", "rpg", "gaussian", 0)
    assert runfolder.finished_summary(config, folder)["iterations"] == 3
    longer = make_config("mario", "rpg", "gaussian", **{**TINY, "iterations": 5})
    assert runfolder.finished_summary(longer, folder) is None
    other = make_config("mario", "rpg", "gaussian", **{**TINY, "lr": 3e-5})
    assert runfolder.finished_summary(other, folder) is None
    assert runfolder.written_by(config, folder) and not runfolder.written_by(other, folder)
    damaged = tmp_path / "copy"
    shutil.copytree(folder, damaged)
    (damaged / "summary.json").write_text("{not json")
    assert runfolder.finished_summary(config, damaged) is None


def test_budget_rules_of_the_two_trainers() -> None:
    """htspg's own runs end at their iterations or their step budget; SB3's at the steps."""
    native = make_config("mario", "rpg", "gaussian", iterations=10, max_env_steps=100)
    assert runfolder.budget_used(native, 10, 5)
    assert runfolder.budget_used(native, 4, 100) and not runfolder.budget_used(native, 4, 99)
    peer = make_config("mario", "sb3-ppo", "gaussian", iterations=10, max_env_steps=100)
    assert runfolder.budget_used(peer, 50, 100) and not runfolder.budget_used(peer, 50, 99)


def test_peers_progress_columns_are_the_runners_without_what_sb3_lacks() -> None:
    """One column list; a peer's drops the per-iteration training statistics."""
    from htspg.envs import make_task

    task = make_task("pmc")
    native, peer = runfolder.progress_columns(task), runfolder.progress_columns(task, "sb3")
    assert [c for c in native if c in peer] == peer
    assert {"grad_norm", "success_rate", "near_goal_rate"} <= set(native) - set(peer)
    assert "eval_near_goal_rate" in peer


def test_a_run_records_its_package_versions_outside_its_identity(tmp_path: Path) -> None:
    """config.json records the package versions it trained with; they enter neither the
    config read back, nor its fingerprint, nor the folder's name, so a folder written before
    versions were recorded resumes, and one trained under other versions resumes too, with
    those kept as earlier_versions; a figure's results gather them."""
    config = make_config("mario", "htspg", "cauchy", **{**TINY, "checkpoint_every": 1})
    train(config, tmp_path, progress=False)
    folder = runfolder.run_dir(tmp_path, "mario", "htspg", "cauchy", 0)
    assert folder == runfolder.config_dir(tmp_path, config) / "seed_0"
    path = folder / "config.json"
    written = json.loads(path.read_text())
    assert written["versions"] == package_versions() and "earlier_versions" not in written
    assert runfolder.read_config(folder).fingerprint() == config.fingerprint()
    # as written before versions were recorded: it still resumes, and records them now
    (folder / "summary.json").unlink()
    del written["versions"]
    path.write_text(json.dumps(written))
    longer = make_config("mario", "htspg", "cauchy", **{**TINY, "iterations": 4})
    train(longer, tmp_path, progress=False)
    again = json.loads(path.read_text())
    assert again["versions"] == package_versions() and "earlier_versions" not in again
    # trained so far under other versions: it resumes, and they are kept
    (folder / "summary.json").unlink()
    again["versions"] = {"numpy": "1.0.0"}
    path.write_text(json.dumps(again))
    rows = (folder / "progress.csv").read_text().splitlines()
    longest = make_config("mario", "htspg", "cauchy", **{**TINY, "iterations": 5})
    train(longest, tmp_path, progress=False)
    # resumed, not restarted: the rows so far are kept and one more follows
    after = (folder / "progress.csv").read_text().splitlines()
    assert after[: len(rows)] == rows and len(after) == len(rows) + 1
    last = json.loads(path.read_text())
    assert last["earlier_versions"] == [{"numpy": "1.0.0"}]
    assert last["versions"] == package_versions()
    groups = runfolder.recorded_versions([folder.parent, tmp_path / "nothing-here"])
    assert groups == [
        {"versions": {"numpy": "1.0.0"}, "seed_folders": 1},
        {"versions": package_versions(), "seed_folders": 1},
    ]
