"""The paper's statistics (Sec. 5.4): Wilson intervals, paired percentile bootstrap, sign-flip test.

Every random procedure is deterministic: it builds its own ``numpy.random.Generator`` from an
explicit seed (default :data:`~guidefetch.analysis.config.DEFAULT_SEED`), so the same inputs and
seed give the same interval and p-value run after run, independent of call order.

Defined results for degenerate inputs (all tested):

- ``wilson_interval(0, 0)`` is ``(0.0, 1.0)``: with no trials every proportion is consistent.
- the bootstrap of an empty sample is all-NaN (mean, lo, hi); of constant differences ``c`` it
  is exactly ``(c, c, c)``.
- the sign-flip p-value of an empty sample, or of all-zero differences, is ``1.0`` (no evidence
  against the null); constant non-zero differences give the exact ``2 / 2**n`` when enumerated.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from guidefetch.analysis.config import (
    BOOTSTRAP_RESAMPLES,
    CONFIDENCE,
    DEFAULT_SEED,
    SIGNFLIP_DRAWS,
    SIGNFLIP_EXACT_MAX_N,
    SIGNFLIP_TIE_RTOL,
)


def _z(confidence: float) -> float:
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), found {confidence}")
    return NormalDist().inv_cdf(1.0 - (1.0 - confidence) / 2.0)


def wilson_interval(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``k / n`` (closed form).

    ``lo, hi = (p + z²/2n ∓ z·sqrt(p(1−p)/n + z²/4n²)) / (1 + z²/n)`` with ``p = k/n`` and
    ``z`` the two-sided normal quantile; ``k == 0`` gives lo = 0 and ``k == n`` hi = 1 exactly
    (their exact-arithmetic values). ``n == 0`` returns ``(0.0, 1.0)``.
    """
    if isinstance(k, bool) or isinstance(n, bool) or int(k) != k or int(n) != n:
        raise ValueError(f"wilson_interval needs integer counts, found k={k!r}, n={n!r}")
    k, n = int(k), int(n)
    if n < 0 or not 0 <= k <= n:
        raise ValueError(f"wilson_interval needs 0 <= k <= n, found k={k}, n={n}")
    z = _z(confidence)
    if n == 0:
        return 0.0, 1.0
    p = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    center = (p + z2 / (2.0 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n)) / denom
    # k = 0 and k = n give exactly 0 and 1 in exact arithmetic; rounding would leave ~1e-17
    lo = 0.0 if k == 0 else max(0.0, center - half)
    hi = 1.0 if k == n else min(1.0, center + half)
    return lo, hi


def percentile_linear(values: np.ndarray, q: float) -> float:
    """The ``q``-quantile (0..1) with linear interpolation between order statistics.

    Hyndman–Fan type 7 (numpy's and ``scipy.stats.quantile``'s default "linear"):
    position ``h = (N − 1)·q``, value ``x[⌊h⌋] + (h − ⌊h⌋)·(x[⌊h⌋+1] − x[⌊h⌋])``.
    """
    x = np.sort(np.asarray(values, dtype=np.float64))
    if x.size == 0:
        return math.nan
    h = (x.size - 1) * q
    lo = math.floor(h)
    hi = min(lo + 1, x.size - 1)
    return float(x[lo] + (h - lo) * (x[hi] - x[lo]))


@dataclass(frozen=True)
class BootstrapResult:
    """Paired percentile-bootstrap interval of ``mean(a − b)``."""

    n: int
    mean: float
    lo: float
    hi: float
    n_resamples: int
    confidence: float
    seed: int | None
    distribution: np.ndarray | None = None  # the resampled means, only when asked for


def bootstrap_indices(n: int, n_resamples: int = BOOTSTRAP_RESAMPLES,
                      seed: int = DEFAULT_SEED) -> np.ndarray:
    """The resample indices ``(n_resamples, n)`` the bootstrap draws for ``seed``.

    One ``Generator.integers(0, n, (n_resamples, n))`` call on ``default_rng(seed)`` — the
    same draw ``scipy.stats.bootstrap`` makes for a paired statistic with ``rng=default_rng(seed)``
    and no batching.
    """
    return np.random.default_rng(seed).integers(0, n, (n_resamples, n))


def paired_bootstrap(a, b, *, n_resamples: int = BOOTSTRAP_RESAMPLES, confidence: float = CONFIDENCE,
                     seed: int = DEFAULT_SEED, indices: np.ndarray | None = None,
                     return_distribution: bool = False) -> BootstrapResult:
    """Percentile bootstrap interval of the paired mean difference ``mean(a − b)``.

    Pairs ``(a[i], b[i])`` are resampled together (indices from :func:`bootstrap_indices`,
    or ``indices`` given explicitly, shape ``(n_resamples, n)``); the interval is the
    ``(1 ± confidence)/2`` linear-interpolation quantiles of the resampled means.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"paired_bootstrap needs two 1-D samples of one length, found {a.shape} and {b.shape}")
    _z(confidence)  # validates the level
    d = a - b
    n = d.size
    used_seed: int | None = seed  # None when explicit indices replace the seeded draw
    if indices is not None:
        indices = np.asarray(indices)
        if indices.ndim != 2 or indices.shape[1] != n or (n and (indices.min() < 0 or indices.max() >= n)):
            raise ValueError(f"indices must be (n_resamples, {n}) integers in [0, {n}), found shape {indices.shape}")
        n_resamples, used_seed = indices.shape[0], None
    if n == 0:
        return BootstrapResult(0, math.nan, math.nan, math.nan, n_resamples, confidence, used_seed,
                               np.empty(0) if return_distribution else None)
    if indices is None:
        indices = bootstrap_indices(n, n_resamples, seed)
    means = d[indices].mean(axis=-1)
    alpha = (1.0 - confidence) / 2.0
    lo, hi = percentile_linear(means, alpha), percentile_linear(means, 1.0 - alpha)
    if np.all(d == d[0]):
        lo = hi = float(d[0])  # a constant sample has a point distribution; no rounding spread
    return BootstrapResult(n, float(d.mean()), lo, hi, n_resamples, confidence, used_seed,
                           means if return_distribution else None)


@dataclass(frozen=True)
class SignFlipResult:
    """Two-sided paired sign-flip (randomization) test of ``mean(d) = 0``."""

    n: int
    statistic: float  # |mean(d)|
    p_value: float
    exact: bool  # all 2**n sign vectors enumerated
    n_draws: int  # sign vectors evaluated (2**n when exact)
    seed: int | None


def _tie_floor(obs: float, d: np.ndarray) -> float:
    # sign-flipped sums equal to the observed one in exact arithmetic can differ by rounding
    return obs - SIGNFLIP_TIE_RTOL * max(float(np.abs(d).sum()), 1e-300)


def sign_flip_test(d, *, n_draws: int = SIGNFLIP_DRAWS, seed: int = DEFAULT_SEED,
                   exact: bool | None = None) -> SignFlipResult:
    """Sign-flip test of the paired differences ``d`` (statistic ``|Σ d_i s_i|``, s_i = ±1).

    Exact mode (automatic for ``n <= SIGNFLIP_EXACT_MAX_N``, or ``exact=True``) enumerates all
    ``2**n`` sign vectors, identity included: ``p = #{s : |Σ s·d| >= |Σ d|} / 2**n``.
    Random mode draws ``n_draws`` sign vectors uniformly (seeded) and reports
    ``p = (#{draws with |Σ s·d| >= |Σ d|} + 1) / (n_draws + 1)`` — the observed labelling counted
    as one more draw, so p is never 0 (Phipson & Smyth 2010). Statistics within
    ``SIGNFLIP_TIE_RTOL·Σ|d|`` of the observed one count as ties (>=).
    ``n == 0`` or all-zero ``d`` give ``p = 1.0``.
    """
    d = np.asarray(d, dtype=np.float64)
    if d.ndim != 1:
        raise ValueError(f"sign_flip_test needs a 1-D sample, found shape {d.shape}")
    n = d.size
    if exact is None:
        exact = n <= SIGNFLIP_EXACT_MAX_N
    if n == 0:
        return SignFlipResult(0, math.nan, 1.0, bool(exact), 1 if exact else 0, None if exact else seed)
    obs = abs(float(d.sum()))
    stat = obs / n
    if not np.any(d):
        return SignFlipResult(n, 0.0, 1.0, bool(exact), 2**n if exact else n_draws, None if exact else seed)
    floor = _tie_floor(obs, d)
    if exact:
        if n > 30:
            raise ValueError(f"exact sign-flip enumeration of n={n} (2**{n} vectors) is too large; use exact=False")
        count = 0
        # enumerate in blocks of 2**16 sign vectors; bit j of the vector index flips d[j]
        block = 1 << min(n, 16)
        bits = np.arange(n, dtype=np.int64)
        for start in range(0, 1 << n, block):
            idx = np.arange(start, min(start + block, 1 << n), dtype=np.int64)
            signs = 1.0 - 2.0 * ((idx[:, None] >> bits) & 1)
            count += int(np.count_nonzero(np.abs(signs @ d) >= floor))
        return SignFlipResult(n, stat, count / float(1 << n), True, 1 << n, None)
    if n_draws < 1:
        raise ValueError(f"n_draws must be >= 1, found {n_draws}")
    rng = np.random.default_rng(seed)
    count = 0
    total = float(d.sum())
    nbytes = (n + 7) // 8
    chunk = max(1, min(n_draws, 2_000_000 // n))
    for start in range(0, n_draws, chunk):
        m = min(chunk, n_draws - start)
        # uniform random bits, one per observation: bit 1 flips d_i, so Σ s·d = Σ d − 2·(bits·d)
        bits = np.unpackbits(rng.integers(0, 256, (m, nbytes), dtype=np.uint8), axis=1)[:, :n]
        count += int(np.count_nonzero(np.abs(total - 2.0 * (bits @ d)) >= floor))
    return SignFlipResult(n, stat, (count + 1) / (n_draws + 1), False, n_draws, seed)
