"""The Gymnasium face of Sparse Hopper (docs/design.md §1): Hopper-v5 with the sparse reward.

Importing this module imports MuJoCo; ``import htspg`` registers ``htspg/SparseHopper-v0``
with this module as a lazy entry point, so MuJoCo loads only when the env is made.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import utils
from gymnasium.envs.mujoco.hopper_v5 import HopperEnv
from numpy.typing import NDArray

from htspg.envs.hopper_params import SPARSE_THRESHOLD, SparseHopperParams
from htspg.errors import HtspgError


class SparseHopperEnv(HopperEnv):
    """Gymnasium's ``Hopper-v5`` unchanged except for the reward.

    The reward is ``+1`` on every step where ``x_position - init_qpos[0] > threshold`` and 0
    otherwise. ``init_qpos[0]`` is the model's initial torso x (0), as in LOGO's sparse Hopper
    (``posafter - init_qpos[0]``); the reset noise moves the actual start by at most
    ``reset_noise_scale`` = 0.005. ``info`` keeps everything Hopper-v5 reports (``x_position``,
    ``x_velocity``, the reward terms) plus ``dense_reward``, the Hopper-v5 reward.

    Dynamics, observation, healthy termination and reset noise are Hopper-v5's; the 1000-step
    limit comes from ``max_episode_steps`` at registration. Actions are passed to Hopper-v5 as
    given (MuJoCo clamps the controls to [-1, 1]; the dense reward's control cost sees the
    action as given, as in Hopper-v5).
    """

    def __init__(self, threshold: float = SPARSE_THRESHOLD, **kwargs: Any) -> None:
        # the task's parameters are validated once, by SparseHopperParams; the other kwargs
        # are Hopper-v5's own (render_mode, width, camera_name, ...)
        params = SparseHopperParams(threshold=threshold)
        mode, modes = kwargs.get("render_mode"), HopperEnv.metadata["render_modes"]
        if mode is not None and mode not in modes:
            raise HtspgError(
                f"SparseHopperEnv: render_mode={mode!r} is not supported; allowed: None, "
                + ", ".join(repr(m) for m in modes)
            )
        super().__init__(**kwargs)
        utils.EzPickle.__init__(self, threshold, **kwargs)
        self.threshold = params.threshold

    def render(self) -> Any:
        """Hopper-v5's frame under a render mode; None without one (as the 1-D tasks, where
        Hopper-v5 raises)."""
        if self.render_mode is None:
            return None
        return super().render()

    def step(
        self, action: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        """Hopper-v5's step with the sparse reward; the dense one goes to ``info``."""
        obs, dense_reward, terminated, truncated, info = super().step(action)
        reward = 1.0 if info["x_position"] - self.init_qpos[0] > self.threshold else 0.0
        info["dense_reward"] = float(dense_reward)
        return obs, reward, terminated, truncated, info
