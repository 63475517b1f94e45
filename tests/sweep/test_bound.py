"""The predicted stability bound drawn on the stability study's heat maps: analytic cases and
the independent one-component model of tests/control."""

import numpy as np
import pytest

from cosim.sweep.bound import critical_kappa, kappa_range, spectral_radius

from ..control.test_tracking import delayed_loop_spectral_radius

GAINS = [(0.3, 0.1), (0.4, 0.2), (0.5, 0.3), (0.6, 0.1), (0.7, 0.3)]


@pytest.mark.parametrize("lam, gam", GAINS)
def test_matched_loop_has_the_cascade_roots(lam, gam):
    """κ = 1 without delay: the velocity error decays by 1 − λ per sample, the position error by
    the roots of z² − (1 − γ/2) z + γ/2 (docs/control.md)."""
    roots = np.roots([1.0, -(1 - gam / 2), gam / 2])
    assert spectral_radius(1.0, lam, gam, delayed=False) == pytest.approx(max(1 - lam, *abs(roots)), rel=1e-9)


@pytest.mark.parametrize("lam, gam", GAINS)
def test_undelayed_loop_loses_stability_at_two_over_lambda(lam, gam):
    """At κ = 2/λ a mode alternates sign (z = −1) with the position still: κλ = 2 whatever γ."""
    assert critical_kappa(lam, gam, delayed=False) == pytest.approx(2 / lam, rel=1e-9)


@pytest.mark.parametrize("lam, gam", GAINS)
def test_delayed_bound_is_where_the_other_model_crosses_one(lam, gam):
    kappa = critical_kappa(lam, gam, delayed=True)
    assert delayed_loop_spectral_radius(kappa * (1 - 1e-6), lam, gam) < 1.0
    assert delayed_loop_spectral_radius(kappa * (1 + 1e-6), lam, gam) > 1.0


def test_less_true_added_mass_means_kappa_above_one():
    ranges = kappa_range([0.2, 0.5, 1.0, 1.5])
    assert ranges[1.0] == pytest.approx((1.0, 1.0), rel=1e-9)
    assert 1.0 <= ranges[0.5][0] <= ranges[0.5][1] <= ranges[0.2][1]
    assert ranges[1.5][0] <= ranges[1.5][1] <= 1.0
