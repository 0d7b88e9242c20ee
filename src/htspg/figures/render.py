"""Videos and frame strips of trained Sparse Hopper policies (MuJoCo offscreen rendering).

Rendering runs on the CPU through OSMesa (``MUJOCO_GL=osmesa``, Debian's ``libosmesa6``:
``make render-deps``). MuJoCo picks its GL backend when it is first imported, so callers that
may already have imported it (a ``reproduce`` run) render in a fresh process:
``python -m htspg.figures.render strip OUT.png LABEL=RUN_DIR ...``.

The policy is played as it is evaluated — the stochastic policy of the run's final parameters,
its noise from a generator seeded by ``seed``, or with ``deterministic`` its location — in
``htspg/SparseHopper-v0``, for at most the task's 1000 steps or until the hopper falls.
"""

from __future__ import annotations

import argparse
import io
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from htspg.errors import HtspgError
from htspg.runs.folder import FinishedRun, load_run

Frame = NDArray[np.uint8]


@dataclass(frozen=True)
class Episode:
    """Rendered frames of one episode and the steps it lasted."""

    frames: list[Frame]
    frame_steps: list[int]
    steps: int
    sparse_return: float


def renderable_run(run_dir: Path | str) -> FinishedRun:
    """A seed folder (or the first seed of a configuration folder) written by ``train``, of a
    task that can be rendered, read back."""
    folder = Path(run_dir)
    if not (folder / "config.json").exists():
        seeds = sorted(folder.glob("seed_*"))
        if not seeds:
            raise HtspgError(f"{folder} is not a seed folder (no config.json) and holds none")
        folder = seeds[0]
    run = load_run(folder)
    if not run.task.renderable:
        raise HtspgError(
            f"{folder} trained on {run.config.env}, which has no MuJoCo scene; rendering needs "
            "a Sparse Hopper run"
        )
    return run


def play(
    run: FinishedRun,
    *,
    seed: int = 0,
    every: int = 1,
    max_frames: int | None = None,
    size: int = 240,
    deterministic: bool = False,
) -> Episode:
    """Play one episode of a finished run's final policy (:func:`renderable_run` reads one),
    rendering every ``every``-th step (its stochastic policy, or with ``deterministic`` its
    location: the noise set to zero)."""
    os.environ.setdefault("MUJOCO_GL", "osmesa")
    import gymnasium as gym

    import htspg.envs  # noqa: F401  (registers the tasks' Gymnasium ids)

    policy, task = run.policy, run.task
    actor = policy.numpy_actor(run.theta[None])
    rng = np.random.default_rng(seed)
    env = gym.make(
        task.env_id,
        render_mode="rgb_array",
        width=size,
        height=size,
        camera_name="track",  # Hopper's own camera, following the torso's centre of mass
    )
    frames, frame_steps, total = [], [], 0.0
    try:
        obs, _ = env.reset(seed=seed)
        t, done = 0, False
        while not done:
            if t % every == 0 and (max_frames is None or len(frames) < max_frames):
                frames.append(np.asarray(env.render(), dtype=np.uint8))
                frame_steps.append(t)
            noise = policy.family.standard_noise(rng, (1, policy.act_dim))
            if deterministic:
                noise = np.zeros_like(noise)
            action = actor(np.asarray(obs, dtype=np.float64)[None], np.zeros(1, np.int64), noise)
            obs, reward, terminated, truncated, _ = env.step(task.clip_action(action)[0])
            total += float(reward)
            t += 1
            done = terminated or truncated
        frames.append(np.asarray(env.render(), dtype=np.uint8))
        frame_steps.append(t)
    finally:
        env.close()
    return Episode(frames, frame_steps, t, total)


#: colours of a GIF's one palette: the sky, the floor's two squares and the body's shades
#: need far fewer than 256, and one palette for all frames lets unchanged pixels compress
GIF_COLORS = 64
#: frames, evenly spaced, whose colours the palette is fitted to
PALETTE_SAMPLES = 8


def gif_bytes(frames: list[Frame], fps: int = 25) -> bytes:
    """The frames as a looping GIF at ``fps``: one palette of :data:`GIF_COLORS` colours,
    fitted to a few frames spread over the episode, without dithering (a dithered floor
    changes in every frame, which is what makes a GIF large): hopper-heavy-tailed's 12 GIFs
    take 3.3 MB so, 8.3 MB with a palette per frame."""
    from PIL import Image

    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)).convert("RGB") for f in frames]
    sample = images[:: max(1, len(images) // PALETTE_SAMPLES)]
    width, height = images[0].size
    montage = Image.new("RGB", (width, height * len(sample)))
    for i, image in enumerate(sample):
        montage.paste(image, (0, height * i))
    palette = montage.quantize(colors=GIF_COLORS)
    indexed = [image.quantize(palette=palette, dither=Image.Dither.NONE) for image in images]
    buffer = io.BytesIO()
    indexed[0].save(
        buffer,
        format="GIF",
        save_all=True,
        append_images=indexed[1:],
        duration=int(1000 / fps),
        loop=0,
        optimize=True,
    )
    return buffer.getvalue()


def write_video(frames: list[Frame], path: Path | str, fps: int = 25) -> Path:
    """Write frames as a GIF (Pillow) or an MP4 (imageio's ffmpeg plugin), atomically: a
    reader sees the old file or the whole new one."""
    from htspg.atomic import atomic_path, atomic_write_bytes

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".gif":
        atomic_write_bytes(path, gif_bytes(frames, fps))
    elif suffix == ".mp4":
        try:
            import imageio.v2 as imageio

            with atomic_path(path) as tmp:
                imageio.mimwrite(tmp, frames, fps=fps)
        except (ImportError, ValueError, RuntimeError) as exc:
            raise HtspgError(
                f"writing {path} needs imageio's ffmpeg plugin (pip install imageio-ffmpeg); "
                f"write a .gif instead ({exc})"
            ) from exc
    else:
        raise HtspgError(f"--out {path} must end in .gif or .mp4")
    return path


def write_strip(rows: dict[str, Episode], path: Path | str, frames_per_row: int = 8) -> Path:
    """A PNG with one row of evenly spaced frames per labelled episode (one evaluation
    episode of each final policy), each row headed by its label and the steps survived."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from htspg.atomic import atomic_write_bytes

    fig = plt.figure(figsize=(1.6 * frames_per_row, 2.2 * len(rows)), layout="constrained")
    subfigs = np.atleast_1d(fig.subfigures(len(rows), 1))
    for subfig, (label, episode) in zip(subfigs, rows.items(), strict=True):
        subfig.suptitle(f"{label}: {episode.steps} steps survived", fontsize=9)
        axes = np.atleast_1d(subfig.subplots(1, frames_per_row))
        picks = np.unique(np.linspace(0, len(episode.frames) - 1, frames_per_row).round())
        for c, ax in enumerate(axes):
            ax.set_xticks([])
            ax.set_yticks([])
            if c < len(picks):
                k = int(picks[c])
                ax.imshow(episode.frames[k])
                ax.set_title(f"t = {episode.frame_steps[k]}", fontsize=8)
            else:
                ax.set_visible(False)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(Path(path), buf.getvalue())
    return Path(path)


#: a GIF beside a strip: every 4th step at 25 frames/s (a 1000-step episode in 10 s), 160 px
#: (the strip shows its frames at 160 px as well; the GIFs of a figure stay a few MB)
GIF_EVERY = 4
GIF_SIZE = 160


def gif_name(label: str) -> str:
    """A file name for a labelled episode's GIF: lower case, words joined by ``-``."""
    words = "".join(c if c.isascii() and c.isalnum() else " " for c in label.lower()).split()
    return "-".join(words) + ".gif"


def strip(
    path: Path | str, runs: dict[str, FinishedRun], seed: int = 0, gif_dir: Path | None = None
) -> dict[str, int]:
    """Render one episode of each run, write the strip (and, with ``gif_dir``, each episode
    as a GIF named by :func:`gif_name`), return the steps each survived."""
    every, size = (10, 240) if gif_dir is None else (GIF_EVERY, GIF_SIZE)
    episodes = {label: play(run, seed=seed, every=every, size=size) for label, run in runs.items()}
    write_strip(episodes, path)
    for label, episode in episodes.items() if gif_dir is not None else ():
        write_video(episode.frames, Path(gif_dir) / gif_name(label))
    return {label: e.steps for label, e in episodes.items()}


def strip_in_subprocess(
    path: Path, runs: dict[str, Path], seed: int = 0, gif_dir: Path | None = None
) -> dict[str, int]:
    """:func:`strip` in a fresh Python process with ``MUJOCO_GL=osmesa``."""
    import json
    import subprocess

    args = [sys.executable, "-m", "htspg.figures.render", "strip", str(path), "--seed", str(seed)]
    args += ["--gifs", str(gif_dir)] if gif_dir is not None else []
    args += [f"{label}={run}" for label, run in runs.items()]
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa")}
    done = subprocess.run(args, capture_output=True, text=True, env=env, check=False)
    if done.returncode:
        raise HtspgError(f"rendering the frame strip failed: {done.stderr.strip()[-2000:]}")
    return dict(json.loads(done.stdout.strip().splitlines()[-1]))


def main(argv: list[str] | None = None) -> int:
    """``python -m htspg.figures.render strip OUT.png LABEL=RUN_DIR ... [--seed N]
    [--gifs DIR]``."""
    import json

    parser = argparse.ArgumentParser(prog="python -m htspg.figures.render")
    parser.add_argument("command", choices=["strip"])
    parser.add_argument("out")
    parser.add_argument("runs", nargs="+", help="LABEL=RUN_DIR")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--gifs", help="also write each episode as a GIF into this folder")
    args = parser.parse_args(argv)
    # a label may hold "=" (ν=2); htspg's run folders never do: split at the last one
    runs = dict(item.rsplit("=", 1) for item in args.runs)
    gif_dir = Path(args.gifs) if args.gifs else None
    finished = {label: renderable_run(folder) for label, folder in runs.items()}
    survived = strip(args.out, finished, args.seed, gif_dir)
    print(json.dumps(survived))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
