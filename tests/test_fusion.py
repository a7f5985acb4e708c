"""Kalman fusion (policies/fusion.py): consistency (NIS), weighting, dropout of the primary (NaN, raising), the
filterpy column-vector trap, the registered "fused" source."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.sources import WrenchEstimate, make_source
from policies.fusion import FusedSource, FusionConfig, nis_consistency


class FakeSource:
    """A source that reports ``truth + N(0, std)`` (seeded); ``fail`` = 'nan' | 'raise' | None per tick."""

    def __init__(self, truth, std, seed, horizons_s=(0.1,), observed=None):
        self.n_streams = 1
        self.horizons_s = tuple(horizons_s)
        self.truth = truth  # callable k -> (6,)
        self.std = np.broadcast_to(np.asarray(std, dtype=float), (6,)).copy()
        self.rng = np.random.default_rng(seed)
        self.k = 0
        self.fail = None
        self.observed = observed

    def reset(self, stream_ids=None, **kwargs):
        self.k = 0

    def update(self, q, u, measurement=None):
        self.k += 1
        if self.fail == "raise":
            raise RuntimeError("estimator crashed")
        w = self.truth(self.k) + self.rng.normal(0.0, 1.0, 6) * self.std
        if self.observed is not None:
            w[[i for i in range(6) if i not in self.observed]] = 0.0
        if self.fail == "nan":
            w[:] = np.nan
        mean = np.repeat(w[None, None], len(self.horizons_s), axis=1)
        std = np.repeat(self.std[None, None], len(self.horizons_s), axis=1)
        ok = np.array([self.fail is None])
        return WrenchEstimate(mean, std, ok, np.array([True]))


def _const(value):
    v = np.asarray(value, dtype=float)
    return lambda k: v


TRUTH = np.array([-80.0, 5.0, -150.0, 2.0, 20.0, -1.0])


def _run(fused, n):
    q, u = np.zeros((1, 6)), np.zeros((1, 6))
    return [fused.update(q, u) for _ in range(n)]


def test_consistent_nis_and_inverse_variance_weighting():
    primary = FakeSource(_const(TRUTH), [20, 20, 20, 5, 5, 5], seed=1, horizons_s=(0.0,))
    observer = FakeSource(_const(TRUTH), [200, 150, 200, 50, 60, 50], seed=2, observed=(0, 2, 4))
    # the fake primary's std is exactly its error about the state (no cutting fluctuation to subtract)
    cfg = FusionConfig(std_inflation=1.0, std_floor=0.1, fluctuation_std=0.0, observer_noise_std=(200.0, 200.0, 60.0),
                       observer_lag_s=0.0, rate_noise=50.0)
    fused = FusedSource(primary, observer, config=cfg)
    ests = _run(fused, 3000)
    c = fused.consistency()
    assert c["lo"] <= c["mean_nis"] <= c["hi"] or abs(c["mean_nis_per_dof"] - 1.0) < 0.05
    assert 0.9 <= c["frac_in_step_interval"] <= 0.99
    assert c["mean_dof"] == pytest.approx(9.0)
    last = np.array([e.mean[0, 0] for e in ests[-500:]])
    err = last.mean(axis=0) - TRUTH
    assert np.all(np.abs(err[:3]) < 10.0)
    # the fused std is below the better (primary) measurement's std
    assert np.all(ests[-1].std[0, 0, :3] < 20.0)


def test_bad_std_makes_nis_inconsistent():
    primary = FakeSource(_const(TRUTH), [60, 60, 60, 15, 15, 15], seed=3, horizons_s=(0.0,))
    # the filter is told the primary's std is 10 N while it is 60 N (over-confident): NIS far above χ²
    fused = FusedSource(primary, None, config=FusionConfig(std_inflation=10.0 / 60.0, std_floor=0.1,
                                                           fluctuation_std=0.0, rate_noise=50.0))
    _run(fused, 1000)
    c = fused.consistency()
    assert c["consistent"] == 0.0 and c["mean_nis_per_dof"] > 5.0



class ForecasterLikeSource(FakeSource):
    """Mean = the low-frequency truth + N(0, std) (a smooth forecast), but the *reported* std is the error against the
    instantaneous wrench, which adds the broadband fluctuation the mean does not carry: sqrt(std² + fluct²)."""

    def __init__(self, truth, std, fluct, seed):
        super().__init__(truth, std, seed, horizons_s=(0.0,))
        self.reported = np.sqrt(self.std**2 + np.broadcast_to(np.asarray(fluct, dtype=float), (6,)) ** 2)

    def update(self, q, u, measurement=None):
        est = super().update(q, u, measurement)
        return WrenchEstimate(est.mean, np.repeat(self.reported[None, None], 1, axis=1), est.valid, est.warm)


def test_fluctuation_std_makes_a_forecasters_nis_consistent():
    """A forecaster's std covers the cutting fluctuation its mean leaves out; subtracting that fluctuation from the
    measurement variance (``fluctuation_std``) makes the NIS consistent, counting it (the old floor rule) does not."""
    fluct = np.array([20.0, 20.0, 20.0, 4.0, 4.0, 4.0])
    std = np.array([30.0, 30.0, 30.0, 6.0, 6.0, 6.0])
    per_dof = {}
    for label, extra in (("subtracted", {"fluctuation_std": tuple(fluct)}),
                         ("counted", {"fluctuation_std": None, "std_floor": 0.1})):
        primary = ForecasterLikeSource(_const(TRUTH), std, fluct, seed=11)
        fused = FusedSource(primary, None, config=FusionConfig(rate_noise=50.0, **extra))
        _run(fused, 3000)
        per_dof[label] = fused.consistency()["mean_nis_per_dof"]
    assert abs(per_dof["subtracted"] - 1.0) < 0.1
    expected = float(np.mean(std**2 / (std**2 + fluct**2)))  # R overstates the innovation variance by this ratio
    assert per_dof["counted"] < 0.8 and per_dof["counted"] == pytest.approx(expected, rel=0.25)


def test_fluctuation_std_is_validated():
    with pytest.raises(ValueError, match="fluctuation_std"):
        FusionConfig(fluctuation_std=-1.0)
    with pytest.raises(ValueError, match="fluctuation_std"):
        FusionConfig(fluctuation_std=(1.0, 2.0))

@pytest.mark.parametrize("mode", ["nan", "raise"])
def test_primary_dropout_coasts_on_observer(mode):
    primary = FakeSource(_const(TRUTH), [15, 15, 15, 4, 4, 4], seed=4, horizons_s=(0.1,))
    observer = FakeSource(_const(TRUTH), [100, 150, 100, 50, 30, 50], seed=5, observed=(0, 2, 4))
    fused = FusedSource(primary, observer, config=FusionConfig(observer_noise_std=(100.0, 100.0, 30.0)))
    before = _run(fused, 300)[-1]
    primary.fail = mode
    during = _run(fused, 50)  # 0.5 s dropout
    assert fused.last_used[0].tolist() == [False, True]  # the primary is skipped, the observer used
    primary.fail = None
    after = _run(fused, 300)[-1]
    assert all(e.valid[0] for e in during)  # still valid: the observer carries fx, fz, my
    assert all(np.all(np.isfinite(e.mean)) and np.all(np.isfinite(e.std)) for e in during)
    # covariance grows during the dropout, most on what nobody measures (fy, mx, mz)
    assert np.all(during[-1].std[0, 0] > before.std[0, 0])
    assert np.all(during[-1].std[0, 0, [1, 3, 5]] > 2 * before.std[0, 0, [1, 3, 5]])
    assert np.all(np.abs(during[-1].mean[0, 0, [0, 2]] - TRUTH[[0, 2]]) < 120.0)
    np.testing.assert_allclose(after.std[0, 0], before.std[0, 0], rtol=0.2)


def test_without_observer_dropout_longer_than_max_coast_is_invalid():
    primary = FakeSource(_const(TRUTH), 10.0, seed=6)
    fused = FusedSource(primary, None, config=FusionConfig(max_coast_s=0.2))
    _run(fused, 100)
    primary.fail = "nan"
    ests = _run(fused, 50)
    assert ests[10].valid[0] and not ests[-1].valid[0]
    assert np.all(np.isfinite(ests[-1].mean))


def test_state_stays_a_column_vector():
    primary = FakeSource(_const(TRUTH), 10.0, seed=7)
    fused = FusedSource(primary, None)
    _run(fused, 5)
    assert fused.filters[0].x.shape == (15, 1)
    assert fused.filters[0].P.shape == (15, 15)


def test_nis_consistency_on_chi2_samples():
    rng = np.random.default_rng(0)
    nis = rng.chisquare(3, 5000)
    c = nis_consistency(nis, np.full(5000, 3))
    assert c["consistent"] == 1.0 and c["lo"] < 3.0 < c["hi"]
    assert abs(c["frac_in_step_interval"] - 0.95) < 0.02
    assert nis_consistency(np.zeros(0), np.zeros(0))["n"] == 0.0


def test_bad_config_refused():
    with pytest.raises(ValueError, match="FusionConfig"):
        FusionConfig(std_inflation=-1.0)
    with pytest.raises(ValueError, match="FusionConfig"):
        FusionConfig(rate_noise=(1.0, 2.0))
    with pytest.raises(ValueError, match="at least one"):
        FusedSource(None, None)


def test_registered_fused_source_with_sensor_primary():
    fused = make_source("fused", primary="sensor", static_s=0.1, observer=False)
    assert isinstance(fused, FusedSource)
    q, u = np.zeros((1, 6)), np.zeros((1, 6))
    for k in range(40):
        est = fused.update(q, u, np.array([[1.0, 0.0, -100.0 if k > 20 else 0.0, 0.0, 0.0, 0.0]]))
    assert est.valid[0] and est.mean.shape == (1, 1, 6) and est.mean[0, 0, 2] < -50.0


def test_bias_state_on_the_primary_trusts_an_unbiased_observer_for_the_level():
    """A learned primary reading fz 40 N high and an unbiased (noisy) observer: with the bias state on the observer
    (the Δp setting) the fused level follows the primary; on the primary (the load-pressure setting) the observer
    pins the level and the primary's bias is estimated."""
    bias = np.array([0.0, 0.0, 40.0, 0.0, 0.0, 0.0])
    fz = {}
    for state in ("observer", "primary"):
        primary = FakeSource(lambda k: TRUTH + bias, [15, 15, 15, 3, 3, 3], seed=21, horizons_s=(0.0,))
        observer = FakeSource(_const(TRUTH), [60, 150, 60, 50, 20, 50], seed=22, observed=(0, 2, 4))
        cfg = FusionConfig(bias_state=state, fluctuation_std=0.0, std_floor=0.1, observer_lag_s=0.0,
                           observer_noise_std=(60.0, 60.0, 20.0), rate_noise=50.0)
        ests = _run(FusedSource(primary, observer, config=cfg), 3000)
        fz[state] = np.mean([e.mean[0, 0, 2] for e in ests[-1000:]]) - TRUTH[2]
    assert abs(fz["observer"] - 40.0) < 10.0
    assert abs(fz["primary"]) < 10.0
    with pytest.raises(ValueError, match="bias_state"):
        FusionConfig(bias_state="both")
