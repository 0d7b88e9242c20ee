"""The policy families (docs/design.md §2) checked against scipy.stats."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
import scipy.stats
import torch

from htspg import distributions
from htspg.distributions import Family, family_names, make_family, register_family
from htspg.errors import HtspgError

ALL_NAMES = ["gaussian", "cauchy", "laplace", "student-t", "logistic", "gen-gaussian", "gumbel"]
#: every family with its default shape, plus non-default shapes of the two shaped ones
CASES: list[tuple[str, dict[str, float]]] = [(name, {}) for name in ALL_NAMES] + [
    ("student-t", {"nu": 1.5}),
    ("student-t", {"nu": 5.0}),
    ("gen-gaussian", {"shape": 0.8}),
    ("gen-gaussian", {"shape": 1.5}),
]
HEAVY = {"cauchy", "student-t"}
CASE_IDS = [name + "".join(f"-{k}={v}" for k, v in p.items()) for name, p in CASES]
#: the families whose -log p has finite variance, so a Monte-Carlo entropy is meaningful
LIGHT_CASES = [case for case in CASES if case[0] not in HEAVY]
LIGHT_IDS = [i for i, case in zip(CASE_IDS, CASES, strict=True) if case[0] not in HEAVY]
LOC_SCALES = [(0.0, 1.0), (1.5, 0.3), (-2.0, 4.0)]
N_SAMPLES = 5000


def _family(name: str, params: dict[str, float]) -> Family:
    return make_family(name, **params)


def _torch_dist(family: Family, loc: float, scale: float) -> torch.distributions.Distribution:
    return family.distribution(
        torch.tensor(loc, dtype=torch.float64), torch.tensor(scale, dtype=torch.float64)
    )


def test_family_names_are_the_spec_ones() -> None:
    """The registry holds exactly the families of docs/design.md §2, in order."""
    assert family_names() == ALL_NAMES
    assert make_family("student-t").params == {"nu": 2.0}
    assert make_family("gen-gaussian", shape=0.8).params == {"shape": 0.8}
    assert {n for n in ALL_NAMES if make_family(n).heavy_tailed} == HEAVY


@pytest.mark.parametrize(("name", "params"), CASES, ids=CASE_IDS)
@pytest.mark.parametrize(("loc", "scale"), LOC_SCALES)
def test_log_prob_matches_scipy(
    name: str, params: dict[str, float], loc: float, scale: float
) -> None:
    """log_prob equals scipy's logpdf, far tails included."""
    family = _family(name, params)
    z = np.array([-1e3, -50.0, -7.0, -2.0, -1.0, -0.3, 0.0, 0.1, 1.0, 3.0, 12.0, 50.0, 1e3])
    x = loc + scale * z
    ours = _torch_dist(family, loc, scale).log_prob(torch.tensor(x, dtype=torch.float64))
    assert ours.dtype == torch.float64
    with np.errstate(over="ignore", under="ignore"):
        ref = family.scipy(loc, scale).logpdf(x)
    finite = np.isfinite(ref)
    assert finite[1:-1].all()
    np.testing.assert_allclose(ours.numpy()[finite], ref[finite], rtol=1e-9, atol=1e-9)
    # scipy returns -inf where its density underflows (e.g. laplace's log(pdf) at 1e3 scales);
    # there ours must be -inf too or a log-density below the smallest positive double
    assert np.all(ours.numpy()[~finite] < np.log(np.finfo(np.float64).tiny))


def test_laplace_far_tail_is_exact() -> None:
    """Where scipy's laplace logpdf underflows, ours is still the exact -|z| - log(2σ)."""
    dist = _torch_dist(make_family("laplace"), 1.0, 2.0)
    x = torch.tensor([1.0 - 2e3, 1.0 + 2e3], dtype=torch.float64)
    np.testing.assert_allclose(dist.log_prob(x).numpy(), -1e3 - np.log(4.0), rtol=1e-12)


@pytest.mark.parametrize(("name", "params"), CASES, ids=CASE_IDS)
def test_log_prob_batches_and_integrates_to_one(name: str, params: dict[str, float]) -> None:
    """Batched locations broadcast, and the density integrates to one."""
    family = _family(name, params)
    loc = torch.tensor([[0.0], [1.0]], dtype=torch.float64)
    scale = torch.tensor([0.5, 2.0], dtype=torch.float64)
    dist = family.distribution(loc, scale)
    x = torch.tensor([0.3, -0.7], dtype=torch.float64)
    lp = dist.log_prob(x)
    assert lp.shape == (2, 2)
    for i in range(2):
        for j in range(2):
            ref = family.scipy(float(loc[i, 0]), float(scale[j])).logpdf(float(x[j]))
            assert float(lp[i, j]) == pytest.approx(ref, rel=1e-9)
    ref_dist = family.scipy(0.0, 1.0)
    unit = _torch_dist(family, 0.0, 1.0)
    grid = np.linspace(-30, 30, 60_001)
    ours = np.exp(unit.log_prob(torch.tensor(grid, dtype=torch.float64)).numpy())
    tail = ref_dist.cdf(-30) + ref_dist.sf(30)
    assert np.trapezoid(ours, grid) + tail == pytest.approx(1.0, abs=2e-4)


@pytest.mark.parametrize(("name", "params"), CASES, ids=CASE_IDS)
@pytest.mark.parametrize(("loc", "scale"), LOC_SCALES[1:])
def test_standard_noise_matches_scipy(
    name: str, params: dict[str, float], loc: float, scale: float
) -> None:
    """loc + scale·ε with ε from `standard_noise` passes a KS test against scipy."""
    family = _family(name, params)
    eps = family.standard_noise(np.random.default_rng(2024), (N_SAMPLES,))
    assert eps.shape == (N_SAMPLES,)
    assert family.standard_noise(np.random.default_rng(0), (3, 4)).shape == (3, 4)
    result = scipy.stats.kstest(loc + scale * eps, family.scipy(loc, scale).cdf)
    assert result.pvalue > 1e-3, result


@pytest.mark.parametrize(("name", "params"), CASES, ids=CASE_IDS)
@pytest.mark.parametrize(("loc", "scale"), LOC_SCALES[1:])
def test_torch_sample_matches_scipy(
    name: str, params: dict[str, float], loc: float, scale: float
) -> None:
    """The torch distribution's own `.sample()` passes a KS test against scipy."""
    family = _family(name, params)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(2024)
        dist = _torch_dist(family, loc, scale)
        try:
            samples = dist.sample((N_SAMPLES,))
        except NotImplementedError:
            pytest.skip(f"{name} has no torch sampler")
    assert samples.shape == (N_SAMPLES,)
    assert samples.dtype == torch.float64
    result = scipy.stats.kstest(samples.numpy(), family.scipy(loc, scale).cdf)
    assert result.pvalue > 1e-3, result


@pytest.mark.parametrize(("name", "params"), CASES, ids=CASE_IDS)
def test_ks_test_has_power(name: str, params: dict[str, float]) -> None:
    """The sampling tests can fail: samples with the wrong scale are rejected."""
    family = _family(name, params)
    eps = family.standard_noise(np.random.default_rng(2024), (N_SAMPLES,))
    assert scipy.stats.kstest(1.3 * eps, family.scipy(0.0, 1.0).cdf).pvalue < 1e-3


@pytest.mark.parametrize(("name", "params"), CASES, ids=CASE_IDS)
@pytest.mark.parametrize(("loc", "scale"), LOC_SCALES)
def test_entropy_matches_scipy(
    name: str, params: dict[str, float], loc: float, scale: float
) -> None:
    """The closed-form entropy equals scipy's."""
    family = _family(name, params)
    if not family.closed_form_entropy:
        pytest.skip(f"{name} has no closed-form entropy")
    ours = _torch_dist(family, loc, scale).entropy()
    assert float(ours) == pytest.approx(float(family.scipy(loc, scale).entropy()), rel=1e-9)


@pytest.mark.parametrize(("name", "params"), LIGHT_CASES, ids=LIGHT_IDS)
def test_entropy_matches_monte_carlo(name: str, params: dict[str, float]) -> None:
    """For the light-tailed families the entropy is -E[log p] estimated by Monte Carlo."""
    family = _family(name, params)
    loc, scale = 0.7, 1.8
    n = 20_000
    x = loc + scale * family.standard_noise(np.random.default_rng(11), (n,))
    dist = _torch_dist(family, loc, scale)
    neg_logp = -dist.log_prob(torch.tensor(x, dtype=torch.float64)).numpy()
    stderr = neg_logp.std() / np.sqrt(n)
    assert abs(neg_logp.mean() - float(dist.entropy())) < 4 * stderr


def test_unknown_family_names_the_allowed_ones() -> None:
    """An unknown family is a user-facing error listing every registered name."""
    with pytest.raises(HtspgError) as info:
        make_family("nope")
    message = str(info.value)
    assert "nope" in message
    for name in ALL_NAMES:
        assert name in message


@pytest.mark.parametrize(
    ("name", "params"),
    [("gaussian", {"nu": 2.0}), ("student-t", {"nu": 0.0}), ("gen-gaussian", {"shape": -1.0})],
)
def test_bad_parameters_raise(name: str, params: dict[str, float]) -> None:
    """Unknown or invalid shape parameters are user-facing errors."""
    with pytest.raises(HtspgError, match=name):
        make_family(name, **params)


@pytest.fixture
def restore_registry() -> Iterator[None]:
    """Put the module-level family registry back as it was."""
    saved = dict(distributions._FAMILIES)
    yield
    distributions._FAMILIES.clear()
    distributions._FAMILIES.update(saved)


def test_register_family_adds_a_family(restore_registry: None) -> None:
    """A newly registered factory is reachable by name with its parameters."""

    @register_family("test-uniform-noise")
    def _factory(width: float = 1.0) -> Family:
        return Family(
            "test-uniform-noise",
            torch.distributions.Normal,
            lambda rng, shape: rng.uniform(-width, width, shape),
            "norm",
            params={"width": width},
        )

    assert "test-uniform-noise" in family_names()
    assert family_names()[-1] == "test-uniform-noise"
    family = make_family("test-uniform-noise", width=3.0)
    assert family.params == {"width": 3.0}
    noise = family.standard_noise(np.random.default_rng(0), (100,))
    assert np.all(np.abs(noise) <= 3.0) and noise.max() > 1.0
    with pytest.raises(HtspgError) as info:
        make_family("nope")
    assert "test-uniform-noise" in str(info.value)


def test_registry_restored_after_registration() -> None:
    """The registration test leaves the registry as it found it."""
    assert "test-uniform-noise" not in family_names()
