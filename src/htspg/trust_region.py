"""The trust-region policy step of TRPO (Schulman et al. 2015), for every policy family.

One step maximizes the surrogate ``L(θ') = mean_t exp(log π_θ'(a_t|s_t) − log π_old(a_t|s_t)) A_t``
subject to ``mean_s KL(π_θ(·|s) ‖ π_θ'(·|s)) ≤ max_kl``: the natural-gradient direction
``x ≈ F⁻¹ ∇L`` by conjugate gradient (F the Fisher matrix, as the Hessian of the mean KL at
θ, plus ``damping · I``), scaled to the boundary of the quadratic trust region, then
backtracking until the exact KL bound holds and the surrogate improves enough.

The Fisher matrix is exact for every family: ``F = mean_s J_sᵀ M_s J_s`` with ``J_s`` the
Jacobian of (μ_θ(s), log σ_θ) and ``M_s`` the family's Fisher information in those
coordinates — ``[[c_μ/σ², c_×/σ], [c_×/σ, c_σ]]`` per action dimension, the constants
computed once per family by quadrature of its standard score, to 1e-5 relative or better
(Gaussian 1, 0, 2; Cauchy ½, 0, ½; tests check every family against its closed form). This
is LOGO's analytic Fisher-vector product for the Gaussian, generalized.

The KL that the line search bounds, between two members of a family:
``torch.distributions.kl_divergence`` where torch has it for the pair (Gaussian, Cauchy,
Laplace, Gumbel); otherwise (Student-t, logistic, generalized Gaussian) a deterministic
quadrature of ``E_p[log p − log q]``: the trapezoid rule in ``t`` with ``ε = sinh t`` on
``|t| ≤ 12`` with up to 512 nodes, widened (at the same node spacing) until the family's tail
mass beyond ``sinh t`` is below :data:`KL_TAIL_MASS` — a Student-t with ν ≤ 2 has polynomial
tails that ``|ε| ≤ sinh 12 ≈ 8·10⁴`` cuts (15% error at ν = 0.5). Accurate to about 1e-7
relative for the smooth families and about 1e-3 for the generalized Gaussian (whose
log-density has a kink) at the KL sizes of a trust region, KL ≥ 1e-3 (tests compare it with
``scipy`` quadrature).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray
from torch.distributions import Distribution, kl_divergence

from htspg.distributions import Family
from htspg.policies import Policy

Array = NDArray[np.float64]


QUADRATURE_NODES = 512
#: rows per quadrature chunk, bounding the memory of the [nodes, rows, act_dim] evaluation
QUADRATURE_ROWS = 2048
#: the narrowest KL rule, |t| ≤ 12, on which the node counts of :data:`KL_NODE_COUNTS` are set
QUADRATURE_RANGE = 12.0
#: the standard density's mass beyond ±sinh t_max that a KL rule may leave out: the KL's
#: relative truncation error is 10–20× this mass (measured for the Student-t, ν = 0.5 and 1)
KL_TAIL_MASS = 1e-9
FISHER_NODES = 6000
FISHER_RANGE = 30.0


@functools.cache
def _sinh_rule(scipy_name: str, scipy_args: tuple[float, ...], n: int, t_max: float) -> tuple:
    """Nodes ε = sinh t (t on an even, symmetric grid: no node at the centre, where a score
    may be discontinuous) and normalized weights ∝ f(ε) cosh t for the standard density f."""
    import scipy.stats

    t = np.linspace(-t_max, t_max, n)
    eps = np.sinh(t)
    with np.errstate(over="ignore", under="ignore"):
        weight = getattr(scipy.stats, scipy_name)(*scipy_args).pdf(eps) * np.cosh(t)
    keep = np.isfinite(weight) & (weight > 0)
    return eps[keep], weight[keep] / weight[keep].sum()


def _rule(family: Family, n: int, t_max: float) -> tuple[Array, Array]:
    return _sinh_rule(family.scipy_name, tuple(family.scipy_args), n, t_max)


def kl_range(family: Family) -> float:
    """The half-width ``t_max`` of the family's KL rule: :data:`QUADRATURE_RANGE`, or wider
    where the standard density keeps more than :data:`KL_TAIL_MASS` beyond ``±sinh 12``
    (a Student-t with ν below about 2: ν = 1 needs 21, ν = 0.5 needs 41)."""
    return _tail_range(family.scipy_name, tuple(family.scipy_args))


@functools.cache
def _tail_range(scipy_name: str, scipy_args: tuple[float, ...]) -> float:
    import scipy.stats

    tail = float(getattr(scipy.stats, scipy_name)(*scipy_args).isf(KL_TAIL_MASS / 2.0))
    if not np.isfinite(tail):
        return QUADRATURE_RANGE
    return max(QUADRATURE_RANGE, float(np.ceil(np.arcsinh(tail))))


def _scaled_nodes(family: Family, nodes: int) -> int:
    """``nodes`` counted on ``|t| ≤ 12``, scaled to the family's :func:`kl_range` at the same
    spacing (and kept even, so no node falls on the centre)."""
    t_max = kl_range(family)
    if t_max == QUADRATURE_RANGE:
        return nodes
    return 2 * int(np.ceil(nodes * t_max / QUADRATURE_RANGE / 2.0))


def _kl_rule(family: Family, nodes: int) -> tuple[Array, Array]:
    return _rule(family, _scaled_nodes(family, nodes), kl_range(family))


def quadrature_kl(
    family: Family, p: Distribution, q: Distribution, nodes: int | None = None
) -> torch.Tensor:
    """KL(p ‖ q) = E_ε[log p(μ_p + σ_p ε) − log q(μ_p + σ_p ε)] by the sinh-trapezoid rule
    (``p`` and ``q`` of ``family``, each with ``loc`` and ``scale``; ``nodes`` defaults to
    the family's :func:`kl_nodes`; both counted on ``|t| ≤ 12`` and scaled to the family's
    :func:`kl_range`).

    The first term is ``E[log f(ε)] − log σ_p`` for the family's standard density f, the same
    for every state: it is summed once over the nodes, so only ``log q`` is evaluated at the
    nodes of every state and action dimension."""
    n = nodes or kl_nodes(family)
    eps, weight = _kl_rule(family, n)
    shape = (-1, *([1] * p.loc.dim()))
    points = p.loc + p.scale * torch.from_numpy(eps).view(shape)
    log_q = (q.log_prob(points) * torch.from_numpy(weight).view(shape)).sum(0)
    return _mean_log_f(family, n) - torch.log(p.scale) - log_q


_MEAN_LOG_F: dict[tuple[str, tuple[float, ...], int], float] = {}


def _mean_log_f(family: Family, nodes: int) -> float:
    """E[log f(ε)] of the family's standard density f on its ``nodes``-node rule, computed
    once per family and rule (every line-search KL of every state uses it)."""
    key = (family.name, tuple(family.scipy_args), nodes)
    if key not in _MEAN_LOG_F:
        eps, weight = _kl_rule(family, nodes)
        one = torch.ones(1, dtype=torch.float64)
        standard = family.distribution(0.0 * one, one)
        with torch.no_grad():
            log_f = standard.log_prob(torch.from_numpy(eps)) @ torch.from_numpy(weight)
        _MEAN_LOG_F[key] = float(log_f)
    return _MEAN_LOG_F[key]


#: the node counts :func:`kl_nodes` tries, and the relative agreement it asks of them (the
#: line search compares the KL with max_kl ≈ 1e-2: 1e-7 relative is far below any decision)
KL_NODE_COUNTS = (64, 128, 256, QUADRATURE_NODES)
KL_NODE_RTOL = 1e-7
_KL_NODES: dict[tuple[str, tuple[float, ...]], int] = {}


def _choose_kl_nodes(family: Family) -> int:
    def pair(loc: list[float], scale: list[float]) -> Distribution:
        return family.distribution(
            torch.tensor(loc, dtype=torch.float64), torch.tensor(scale, dtype=torch.float64)
        )

    p, q = pair([0.0, 0.0], [1.0, 1.0]), pair([0.02, 0.3], [0.98, 1.2])
    reference = quadrature_kl(family, p, q, 8 * QUADRATURE_NODES)
    for n in KL_NODE_COUNTS:
        if torch.allclose(quadrature_kl(family, p, q, n), reference, rtol=KL_NODE_RTOL, atol=0.0):
            return n
    return QUADRATURE_NODES


def kl_nodes(family: Family) -> int:
    """The fewest nodes of :data:`KL_NODE_COUNTS` whose KL agrees with an 8×-finer rule to
    :data:`KL_NODE_RTOL` on two reference pairs (KL ≈ 4e-4 and 0.05), else
    :data:`QUADRATURE_NODES`: a smooth density (Student-t, logistic) needs 128, the
    generalized Gaussian, whose log-density has a kink at 0, the most."""
    key = (family.name, tuple(family.scipy_args))
    if key not in _KL_NODES:
        _KL_NODES[key] = _choose_kl_nodes(family)
    return _KL_NODES[key]


_FISHER_CONSTANTS: dict[tuple[str, tuple[float, ...]], tuple[float, float, float]] = {}


def _compute_fisher_constants(family: Family) -> tuple[float, float, float]:
    eps, weight = _rule(family, FISHER_NODES, FISHER_RANGE)
    x = torch.from_numpy(eps).requires_grad_(True)
    log_f = family.distribution(torch.zeros_like(x), torch.ones_like(x)).log_prob(x)
    (d_log_f,) = torch.autograd.grad(log_f.sum(), x)
    # scores of log p(a) = log f((a − μ)/σ) − log σ at a = μ + σ ε, times σ for the location
    score_loc = -d_log_f.numpy()
    score_log_scale = score_loc * eps - 1.0
    return (
        float(weight @ (score_loc * score_loc)),
        float(weight @ (score_loc * score_log_scale)),
        float(weight @ (score_log_scale * score_log_scale)),
    )


def fisher_constants(family: Family) -> tuple[float, float, float]:
    """``(c_μ, c_×, c_σ)``: the Fisher information of ``family`` at scale 1 in the coordinates
    (location, log scale): ``E[s_μ²]``, ``E[s_μ s_logσ]``, ``E[s_logσ²]``."""
    key = (family.name, tuple(family.scipy_args))
    if key not in _FISHER_CONSTANTS:
        _FISHER_CONSTANTS[key] = _compute_fisher_constants(family)
    return _FISHER_CONSTANTS[key]


def mean_kl(
    policy: Policy, theta_old: torch.Tensor, theta: torch.Tensor, obs: torch.Tensor
) -> torch.Tensor:
    """``mean_s Σ_dims KL(π_old(·|s) ‖ π_θ(·|s))`` over the rows of ``obs`` (one seed's θ).

    A quadrature KL is evaluated in chunks of :data:`QUADRATURE_ROWS` rows.
    """
    rows = np.zeros(len(obs), dtype=np.int64)
    p = policy.distribution(theta_old.detach()[None], obs, rows)
    q = policy.distribution(theta[None], obs, rows)
    try:
        return kl_divergence(p, q).sum(-1).mean()
    except NotImplementedError:
        pass
    total = obs.new_zeros(())
    for start in range(0, len(obs), QUADRATURE_ROWS):
        chunk = obs[start : start + QUADRATURE_ROWS]
        sub = rows[: len(chunk)]
        p = policy.distribution(theta_old.detach()[None], chunk, sub)
        q = policy.distribution(theta[None], chunk, sub)
        total = total + quadrature_kl(policy.family, p, q).sum()
    return total / len(obs)


def conjugate_gradient(
    matvec: Callable[[torch.Tensor], torch.Tensor],
    b: torch.Tensor,
    iterations: int = 10,
    tolerance: float = 1e-10,
) -> torch.Tensor:
    """Approximately solve ``A x = b`` for symmetric positive-definite ``A`` given ``x ↦ A x``."""
    x = torch.zeros_like(b)
    r, p = b.clone(), b.clone()
    rr = r @ r
    for _ in range(iterations):
        if rr < tolerance:
            break
        ap = matvec(p)
        alpha = rr / (p @ ap)
        x = x + alpha * p
        r = r - alpha * ap
        rr_new = r @ r
        p = r + (rr_new / rr) * p
        rr = rr_new
    return x


def fisher_vector_product(
    policy: Policy, theta: torch.Tensor, obs: torch.Tensor, damping: float = 0.0
) -> Callable[[torch.Tensor], torch.Tensor]:
    """``v ↦ F v + damping · v`` with F the exact Fisher matrix of π_θ averaged over ``obs``.

    ``F v = mean_s J_sᵀ M_s J_s v``: ``J v`` by the double-backward trick (the gradient of
    ``uᵀ J`` with respect to a dummy ``u``), then one backward pass for ``Jᵀ (M J v)``.
    """
    c_loc, c_cross, c_scale = fisher_constants(policy.family)
    th = theta.detach().clone().requires_grad_(True)
    rows = np.zeros(len(obs), dtype=np.int64)
    dist = policy.distribution(th[None], obs, rows)
    outputs = torch.stack([dist.loc, torch.log(dist.scale)], dim=-1)
    sigma = dist.scale.detach()
    dummy = torch.zeros_like(outputs, requires_grad=True)
    (jt_dummy,) = torch.autograd.grad((outputs * dummy).sum(), th, create_graph=True)

    def product(v: torch.Tensor) -> torch.Tensor:
        (jv,) = torch.autograd.grad(jt_dummy @ v, dummy, retain_graph=True)
        d_loc, d_log_scale = jv[..., 0], jv[..., 1]
        m_jv = torch.stack(
            [
                c_loc * d_loc / sigma**2 + c_cross * d_log_scale / sigma,
                c_cross * d_loc / sigma + c_scale * d_log_scale,
            ],
            dim=-1,
        )
        (fv,) = torch.autograd.grad((outputs * m_jv).sum(), th, retain_graph=True)
        return fv / len(obs) + damping * v

    return product


@dataclass(frozen=True)
class LineSearchResult:
    """The accepted parameters (the start if no fraction was accepted) and how they were found.

    Attributes:
        theta: the new parameters.
        fraction: the accepted fraction of the full step (0: rejected, θ unchanged).
        kl: the mean KL from the start to ``theta``.
        improvement: the surrogate's increase.
    """

    theta: torch.Tensor
    fraction: float
    kl: float
    improvement: float


def backtracking_line_search(
    surrogate: Callable[[torch.Tensor], float],
    kl: Callable[[torch.Tensor], float],
    theta: torch.Tensor,
    full_step: torch.Tensor,
    expected_improvement: float,
    max_kl: float,
    backtracks: int = 10,
    accept_ratio: float = 0.1,
) -> LineSearchResult:
    """Try ``θ + 2^{-k} full_step`` for k = 0, 1, …; accept the first whose KL from θ is at
    most ``max_kl`` and whose surrogate gain is more than ``accept_ratio`` of the linear
    prediction ``2^{-k} expected_improvement``."""
    start = surrogate(theta)
    if not expected_improvement > 0:
        return LineSearchResult(theta, 0.0, 0.0, 0.0)
    for k in range(backtracks):
        fraction = 0.5**k
        candidate = theta + fraction * full_step
        divergence = kl(candidate)
        gain = surrogate(candidate) - start
        if divergence <= max_kl and gain > accept_ratio * fraction * expected_improvement:
            return LineSearchResult(candidate, fraction, divergence, gain)
    return LineSearchResult(theta, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class TrustRegionStep:
    """One trust-region step of one seed.

    Attributes:
        theta: the new parameters.
        gradient_norm: ‖∇L(θ)‖ of the surrogate at the start.
        step_norm: ‖θ_new − θ‖.
        kl: mean KL from the start to the new parameters.
        fraction: the accepted fraction of the full step (0: no step).
    """

    theta: Array
    gradient_norm: float
    step_norm: float
    kl: float
    fraction: float


class _SeedProblem:
    """One seed's surrogate objective and KL around θ_k on its batch of steps."""

    def __init__(
        self,
        policy: Policy,
        theta: Array,
        obs: Array,
        action: Array,
        advantage: Array,
        old_log_prob: Array | None,
    ) -> None:
        self.policy = policy
        self.theta = torch.from_numpy(np.ascontiguousarray(theta, dtype=np.float64))
        self.obs, self.action = torch.from_numpy(obs), torch.from_numpy(action)
        self.advantage = torch.from_numpy(advantage)
        self.rows = np.zeros(len(obs), dtype=np.int64)
        with torch.no_grad():
            self.fixed = (
                torch.from_numpy(old_log_prob)
                if old_log_prob is not None
                else self.log_prob(self.theta)
            )

    def log_prob(self, th: torch.Tensor) -> torch.Tensor:
        """log π_th(a|s) of every step."""
        return self.policy.log_prob(th[None], self.obs, self.action, self.rows)

    def surrogate_t(self, th: torch.Tensor) -> torch.Tensor:
        """The importance-weighted advantage mean, differentiable in ``th``."""
        return (torch.exp(self.log_prob(th) - self.fixed) * self.advantage).mean()

    def surrogate(self, candidate: torch.Tensor) -> float:
        """The surrogate at a candidate θ."""
        with torch.no_grad():
            return float(self.surrogate_t(candidate))

    def kl(self, candidate: torch.Tensor) -> float:
        """The mean KL(π_θk ‖ π_candidate) over the batch's states."""
        with torch.no_grad():
            return float(mean_kl(self.policy, self.theta, candidate, self.obs))


def trust_region_step(
    policy: Policy,
    theta: Array,
    obs: Array,
    action: Array,
    advantage: Array,
    max_kl: float,
    *,
    damping: float = 0.01,
    cg_iterations: int = 10,
    backtracks: int = 10,
    accept_ratio: float = 0.1,
    old_log_prob: Array | None = None,
) -> TrustRegionStep:
    """A TRPO step of one seed's θ ``[d]`` on its batch of steps.

    The importance ratio is taken against ``old_log_prob`` when given (LOGO's guidance step
    uses π_k from before its improvement step), else against π_θ; the KL bound and the Fisher
    matrix are always at θ.
    """
    problem = _SeedProblem(policy, theta, obs, action, advantage, old_log_prob)
    th = problem.theta.clone().requires_grad_(True)
    (grad,) = torch.autograd.grad(problem.surrogate_t(th), th)
    gradient_norm = float(grad.norm())
    unchanged = TrustRegionStep(theta.copy(), gradient_norm, 0.0, 0.0, 0.0)
    if not (np.isfinite(gradient_norm) and gradient_norm > 0):
        return unchanged
    fisher_vector = fisher_vector_product(policy, problem.theta, problem.obs, damping)
    direction = conjugate_gradient(fisher_vector, grad, cg_iterations)
    curvature = float(direction @ fisher_vector(direction))
    if not (np.isfinite(curvature) and curvature > 0):
        return unchanged
    # ½ xᵀFx scaled to max_kl: the step to the boundary of the quadratic trust region.
    full_step = direction * np.sqrt(2.0 * max_kl / curvature)
    result = backtracking_line_search(
        problem.surrogate,
        problem.kl,
        problem.theta,
        full_step,
        float(grad @ full_step),
        max_kl,
        backtracks,
        accept_ratio,
    )
    new_theta = result.theta.detach().numpy().copy()
    return TrustRegionStep(
        new_theta,
        gradient_norm,
        float(np.linalg.norm(new_theta - theta)),
        result.kl,
        result.fraction,
    )
