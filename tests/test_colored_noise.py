"""The coloured noise process: exact N(0, 1) values, a 1/f^β spectrum, one sequence per
environment restarted on request, pink-noise-rl's draws, and a state that continues exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats
from colorednoise import powerlaw_psd_gaussian
from pink.cnrl import ColoredNoiseProcess

from htspg.colored_noise import ColoredNoise, check_color, gaussian_copula, marginal_std
from htspg.distributions import family_names, make_family
from htspg.errors import HtspgError


@pytest.mark.parametrize("beta", [0.0, 0.5, 1.0, 2.0])
@pytest.mark.parametrize("seq_len", [7, 64, 65])
def test_marginal_std_is_the_std_of_powerlaw_psd_gaussian(beta: float, seq_len: int) -> None:
    """The exact formula agrees with the sample variance of 40 000 independent sequences
    (one step of each), which for β = 2 is far from colorednoise's nominal 1."""
    rng = np.random.default_rng(3)
    values = powerlaw_psd_gaussian(beta, (40_000, seq_len), random_state=rng)[:, seq_len // 2]
    variance = marginal_std(beta, seq_len) ** 2
    standard_error = variance * math.sqrt(2 / len(values))
    assert abs(values.var() - variance) < 4 * standard_error


def test_powerlaw_psd_gaussian_alone_is_not_unit_variance() -> None:
    """Why :class:`ColoredNoise` divides by :func:`marginal_std`: at an episode length of 1000
    the raw values have variance 1.07 (pink) and 1.30 (red)."""
    assert marginal_std(1.0, 1000) ** 2 == pytest.approx(1.0737, abs=1e-4)
    assert marginal_std(2.0, 1000) ** 2 == pytest.approx(1.3043, abs=1e-4)


@pytest.mark.parametrize("beta", [1.0, 2.0])
def test_every_step_is_exactly_standard_normal(beta: float) -> None:
    """Across 3000 independent environments, the values at steps 0, 7 and 40 each pass a KS
    test against N(0, 1)."""
    process = ColoredNoise(beta, n_envs=3000, action_dim=1, seq_len=64, seed=1)
    steps = np.stack([process.sample()[:, 0] for _ in range(41)])
    for t in (0, 7, 40):
        assert scipy.stats.kstest(steps[t], "norm").pvalue > 0.01


@pytest.fixture(scope="module")
def red_steps() -> np.ndarray:
    """The fifth step of 3000 independent red (β = 2) sequences of 2 dimensions."""
    process = ColoredNoise(2.0, n_envs=3000, action_dim=2, seq_len=32, seed=2)
    for _ in range(5):
        z = process.sample()
    return z


@pytest.mark.parametrize(
    ("name", "params"), [(n, {}) for n in family_names()] + [("student-t", {"nu": 0.5})]
)
def test_copula_gives_each_family_its_exact_marginal(
    red_steps: np.ndarray, name: str, params: dict[str, float]
) -> None:
    """F⁻¹(Φ(z)) of a coloured sequence passes a KS test against the family's scipy law."""
    family = make_family(name, **params)
    eps = gaussian_copula(red_steps, family.scipy())
    assert np.isfinite(eps).all()
    for d in range(2):
        assert scipy.stats.kstest(eps[:, d], family.scipy().cdf).pvalue > 0.01


def test_copula_keeps_both_tails_precise() -> None:
    """Far tails go through the survival function: z = ±9 maps to the Cauchy quantiles of
    Φ(∓9) ≈ 1.1e-19 (not to infinity, as F⁻¹(1.0) would), and the Gaussian is left as is."""
    z = np.array([-9.0, -1.0, 0.0, 1.0, 9.0])
    cauchy = gaussian_copula(z, scipy.stats.cauchy())
    tail = scipy.stats.norm.sf(9.0)
    np.testing.assert_allclose(cauchy[-1], 1 / math.tan(math.pi * tail), rtol=1e-9)
    np.testing.assert_allclose(cauchy, -cauchy[::-1], rtol=1e-12)
    assert gaussian_copula(z, scipy.stats.norm()) is not None
    np.testing.assert_array_equal(gaussian_copula(z, scipy.stats.norm()), z)
    np.testing.assert_array_equal(gaussian_copula(z, None), z)


@pytest.mark.parametrize("beta", [1.0, 2.0])
def test_periodogram_slope_is_minus_beta(beta: float) -> None:
    """The mean periodogram of 200 environments' sequences (1024 steps, one block) falls as
    f^(-β): its log-log slope over every nonzero frequency is -β within 0.05."""
    n = 1024
    process = ColoredNoise(beta, n_envs=200, action_dim=1, seq_len=n, seed=4)
    series = np.stack([process.sample()[:, 0] for _ in range(n)], axis=1)
    power = (np.abs(np.fft.rfft(series, axis=1)) ** 2).mean(axis=0)
    freqs = np.fft.rfftfreq(n)
    slope = np.polyfit(np.log(freqs[1:-1]), np.log(power[1:-1]), 1)[0]
    assert slope == pytest.approx(-beta, abs=0.05)


def test_sequences_differ_across_environments_and_depend_only_on_their_own_resets() -> None:
    """Each environment has its own sequence; resetting environment 1 starts a new one there
    and leaves environment 0's continuation exactly as without the reset."""
    a = ColoredNoise(1.0, n_envs=2, action_dim=3, seq_len=50, seed=7)
    b = ColoredNoise(1.0, n_envs=2, action_dim=3, seq_len=50, seed=7)
    first = np.stack([a.sample() for _ in range(10)])
    np.testing.assert_array_equal(first, np.stack([b.sample() for _ in range(10)]))
    assert not np.allclose(first[:, 0], first[:, 1])
    a.reset([1])
    after_reset = np.stack([a.sample() for _ in range(10)])
    without = np.stack([b.sample() for _ in range(10)])
    np.testing.assert_array_equal(after_reset[:, 0], without[:, 0])
    assert not np.allclose(after_reset[:, 1], without[:, 1])


def test_a_reset_starts_a_fresh_block_from_the_environments_generator() -> None:
    """After a reset the environment reads its new block from the start: the block that
    pink-noise-rl's ColoredNoiseProcess draws from the same generator, divided by the exact
    standard deviation. A used-up block is replaced the same way."""
    beta, d, n = 1.0, 2, 16
    process = ColoredNoise(beta, n_envs=3, action_dim=d, seq_len=n, seed=11)
    process.sample()
    state = process.state()
    twin = np.random.Generator(np.random.PCG64())
    twin.bit_generator.state = process._generators[2].bit_generator.state
    process.reset([2])
    pink = ColoredNoiseProcess(beta, size=(d, n), rng=twin)
    ours = np.stack([process.sample()[2] for _ in range(n + 3)], axis=1)
    np.testing.assert_allclose(ours[:, :n], pink.buffer / marginal_std(beta, n), rtol=1e-15)
    pink.reset()
    np.testing.assert_allclose(ours[:, n:], pink.buffer[:, :3] / marginal_std(beta, n))
    assert state["index"] == [1, 1, 1]


def test_state_continues_exactly_even_across_a_used_up_block() -> None:
    """A process rebuilt from :meth:`state` (after resets and a replaced block) gives the
    same continuation as the original, including the next blocks."""
    process = ColoredNoise(2.0, n_envs=3, action_dim=2, seq_len=5, seed=5)
    for step in range(8):
        process.sample()
        if step == 3:
            process.reset([0, 2])
    state = process.state()
    clone = ColoredNoise.from_state(state)
    np.testing.assert_array_equal(
        np.stack([process.sample() for _ in range(12)]),
        np.stack([clone.sample() for _ in range(12)]),
    )
    assert clone.state() == process.state()


def test_set_state_refuses_a_state_of_another_shape() -> None:
    state = ColoredNoise(1.0, n_envs=2, action_dim=1, seq_len=10, seed=0).state()
    with pytest.raises(HtspgError, match="does not fit"):
        ColoredNoise(1.0, n_envs=3, action_dim=1, seq_len=10, seed=0).set_state(state)


@pytest.mark.parametrize("beta", [-0.5, math.nan, math.inf, "pink", True, None])
def test_bad_colour_is_one_clear_error(beta: object) -> None:
    with pytest.raises(HtspgError, match=r"must be a finite number >= 0 \(0 white"):
        check_color(beta)  # type: ignore[arg-type]
    with pytest.raises(HtspgError, match="must be a finite number"):
        ColoredNoise(beta, 1, 1, 10, seed=0)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"n_envs": 0}, "n_envs=0"),
        ({"action_dim": 1.5}, "action_dim=1.5"),
        ({"seq_len": 1}, "seq_len=1"),
    ],
)
def test_bad_shapes_are_one_clear_error(kwargs: dict[str, object], message: str) -> None:
    shape: dict[str, object] = {"n_envs": 2, "action_dim": 1, "seq_len": 10, **kwargs}
    with pytest.raises(HtspgError, match=message):
        ColoredNoise(1.0, seed=0, **shape)  # type: ignore[arg-type]


def test_reset_of_an_unknown_environment_is_one_clear_error() -> None:
    with pytest.raises(HtspgError, match="environment 2 out of range"):
        ColoredNoise(1.0, n_envs=2, action_dim=1, seq_len=10, seed=0).reset([2])


def test_the_module_needs_no_torch() -> None:
    """Any framework's policy can use the process: importing it loads no torch."""
    import subprocess
    import sys

    code = "import sys, htspg.colored_noise; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
