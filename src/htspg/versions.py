"""The versions of the packages that decide a run's numbers, as a run records them.

numpy draws every random stream and does the batched arithmetic, scipy the quadratures and
statistics, torch the scores and the SB3 peers' networks, MuJoCo and Gymnasium Sparse Hopper's
physics, stable-baselines3 the peers' algorithms, SBX (sbx-rl) and JAX the SBX peer's, numba
compiles the 1-D tasks' rollout: a
different version of any of them may move a figure seed by seed (so may the CPU, which no
version names). Each seed folder's ``config.json`` records the versions installed when it
trained (:func:`package_versions`), a figure's ``results.json`` the sets its seeds recorded;
``constraints-reproduce.txt`` pins them for ``htspg reproduce``.
"""

from __future__ import annotations

from importlib import metadata

#: the distributions whose versions a run records, by their package-index names
VERSIONED_PACKAGES = (
    "numpy",
    "scipy",
    "torch",
    "mujoco",
    "gymnasium",
    "stable-baselines3",
    "sbx-rl",
    "jax",
    "numba",
)


def package_versions(names: tuple[str, ...] = VERSIONED_PACKAGES) -> dict[str, str]:
    """``{name: version}`` of those of ``names`` that are installed (SB3, SBX and MuJoCo are
    optional extras: a run without them records no version for them)."""
    found = {}
    for name in names:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return found
