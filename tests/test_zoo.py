"""The rl-zoo3 recipe of docs/sb3.md, for real: ``python -m rl_zoo3.train`` with a heavy-tailed
policy named in a hyperparameter yaml and ``--gym-packages htspg``, then the saved model loaded
back and played with ``python -m rl_zoo3.enjoy``.

Needs the optional extra ``htspg[zoo]`` (skipped without it); slow (``make test-slow``): each
case trains a few thousand steps in a fresh Python process.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3 import PPO, SAC

import htspg.sb3

# found, not imported: importing rl_zoo3 patches Gymnasium's wrappers (TimeLimit's info) for
# the whole test session, which the vector-env tests would then see
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        importlib.util.find_spec("rl_zoo3") is None,
        reason="rl-zoo3 is not installed (pip install -c constraints.txt '.[zoo]')",
    ),
]

ENV_ID = "htspg/Mario1D-v0"
#: the recipe's hyperparameter files, one per algorithm (the zoo's format: env id → values)
HYPERPARAMS = {
    "ppo": f"""\
{ENV_ID}:
  n_envs: 4
  n_timesteps: 4096
  policy: htspg.sb3.HeavyTailedPolicy
  policy_kwargs: "dict(family='cauchy', log_std_init=-2.0)"
  n_steps: 256
  batch_size: 64
""",
    "sac": f"""\
{ENV_ID}:
  n_timesteps: 1500
  policy: htspg.sb3.HeavyTailedSACPolicy
  policy_kwargs: "dict(family='student-t', family_kwargs=dict(nu=3.0), net_arch=[32, 32])"
  learning_starts: 500
  batch_size: 64
  buffer_size: 10000
""",
}
CASES = list(HYPERPARAMS)


def _zoo(tmp_path: Path, module: str, *args: str) -> str:
    """Run ``python -m rl_zoo3.<module>`` in ``tmp_path`` on one thread; its output."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, "-m", f"rl_zoo3.{module}", *args, "--gym-packages", "htspg"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-4000:]
    return done.stdout


@pytest.mark.parametrize("algo", CASES)
def test_zoo_trains_saves_and_enjoys_a_heavy_tailed_policy(tmp_path: Path, algo: str) -> None:
    """Train with the yaml, load ``logs/<algo>/<env>_1/<env>.zip``, then ``rl_zoo3.enjoy``."""
    (tmp_path / "htspg.yml").write_text(HYPERPARAMS[algo])
    common = ["--algo", algo, "--env", ENV_ID, "--device", "cpu", "--num-threads", "1"]
    _zoo(tmp_path, "train", *common, "-conf", "htspg.yml", "-f", "logs", "--seed", "0")
    name = ENV_ID.replace("/", "-")
    path = tmp_path / "logs" / algo / f"{name}_1" / f"{name}.zip"
    assert path.is_file()

    model = {"ppo": PPO, "sac": SAC}[algo].load(path, device="cpu")
    expected = {"ppo": "HeavyTailedPolicy", "sac": "HeavyTailedSACPolicy"}[algo]
    assert type(model.policy) is getattr(htspg.sb3, expected)
    assert model.num_timesteps >= {"ppo": 4096, "sac": 1500}[algo]
    family = "cauchy" if algo == "ppo" else "student-t"
    assert model.policy.family.name == family
    action, _ = model.predict(np.array([[0.9]], np.float32), deterministic=True)
    assert action.shape == (1, 1) and -0.1 <= float(action[0, 0]) <= 0.1

    args = ["-f", "logs", "--exp-id", "1", "-n", "300", "--no-render", "--deterministic"]
    out = _zoo(tmp_path, "enjoy", *common, *args)
    assert "Mean reward" in out and "Episode Reward" in out
