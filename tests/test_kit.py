"""The contract kit itself: expected failures, pickling, fast transforms, covariance checks in isolation."""

from __future__ import annotations

import numpy as np
import pytest

from stochshape import Process, Registry, hookimpl
from stochshape.testing import CheckSkipped, check_component, common_checks, expected_failure, parametrize_with_checks
from stochshape.testing.basis_checks import check_transform_matches_matrix
from stochshape_plugins.covariances import PowerLaw
from stochshape_plugins.harmonics import SphericalHarmonics


class NegativePowerLaw(PowerLaw):
    """Negative eigenvalues: it fails check_eigenvalues, and says so."""

    name = "negative-power-law"
    check_params = ({"alpha": 2.0},)
    xfail_checks = {"check_eigenvalues": "the eigenvalues are negated on purpose, to test the kit"}

    def eigenvalues(self, basis):
        return -super().eigenvalues(basis)


def test_an_expected_failure_is_reported_with_its_reason():
    report = check_component(NegativePowerLaw)
    assert report.xfailed and all("check_eigenvalues" in k for k in report.xfailed)
    assert set(report.xfailed.values()) == {NegativePowerLaw.xfail_checks["check_eigenvalues"]}
    assert not any("check_eigenvalues" in k for k in report.passed)


class Fine(PowerLaw):
    name = "fine-power-law"
    check_params = ({"alpha": 2.0},)
    xfail_checks = {"check_regularity": "believed to fail"}


def test_an_expected_failure_that_passes_is_reported():
    report = check_component(Fine)
    assert report.xpassed and all("check_regularity" in k for k in report.xpassed)


def test_an_expected_failure_must_name_a_check_and_a_reason():
    class Typo(PowerLaw):
        name = "typo-power-law"
        check_params = ({"alpha": 2.0},)
        xfail_checks = {"check_eigenvalue": "a typo"}

    with pytest.raises(AssertionError, match="no check of a covariance"):
        check_component(Typo)

    class NoReason(PowerLaw):
        name = "no-reason"
        check_params = ({"alpha": 2.0},)
        xfail_checks = {"check_eigenvalues": " "}

    with pytest.raises(AssertionError, match="needs a reason"):
        check_component(NoReason)


def test_parametrize_marks_expected_failures():
    mark = parametrize_with_checks([NegativePowerLaw])
    params = mark.args[1]
    marked = [p for p in params if p.marks]
    assert marked and all("check_eigenvalues" in p.id for p in marked)
    assert all(m.name == "xfail" and m.kwargs["reason"] for p in marked for m in p.marks)
    assert expected_failure(NegativePowerLaw, marked[0].values[0]) == NegativePowerLaw.xfail_checks["check_eigenvalues"]


class HoldsALambda(Process):
    """A process whose parameter is a lambda: it runs, but cannot travel to a Dask worker."""

    name = "holds-a-lambda"

    def __init__(self, *, rate=lambda t: 1.0) -> None:
        self.rate = rate

    def drive(self, x0, times, eigenvalues, noise):
        steps = np.sqrt(np.diff(times))[:, None, None] * np.sqrt(eigenvalues)[None, :, None]
        return np.concatenate([np.broadcast_to(x0, (len(noise), 1, *x0.shape)), x0 + np.cumsum(noise * steps, 1)], 1)


def test_pickling_is_checked():
    with pytest.raises(AssertionError, match="cannot be pickled"):
        common_checks.check_pickle_roundtrip(HoldsALambda, {})
    common_checks.check_pickle_roundtrip(SphericalHarmonics, {"max_degree": 3})

    class Local(PowerLaw):
        name = "local-power-law"

    with pytest.raises(CheckSkipped, match="top level of a module"):
        common_checks.check_pickle_roundtrip(Local, {})


class WrongTransform(SphericalHarmonics):
    """A fast path that is off by 1e-6: the kit must catch it."""

    name = "wrong-transform"
    has_transform = True

    def check_transform(self):
        pass

    def transform_synthesis(self, coefficients, points):
        return coefficients @ self.evaluate(points).T + 1e-6


class RightTransform(WrongTransform):
    name = "right-transform"

    def transform_synthesis(self, coefficients, points):
        return coefficients @ self.evaluate(points).T


def test_a_fast_transform_must_equal_the_matrix_path():
    with pytest.raises(AssertionError, match="differs from the matrix product"):
        check_transform_matches_matrix(WrongTransform, {"max_degree": 4})
    check_transform_matches_matrix(RightTransform, {"max_degree": 4})


class BrokenBasis(SphericalHarmonics):
    """A third-party basis whose frequencies are zero: any power law of it is infinite."""

    name = "broken-frequencies"

    @property
    def frequencies(self):
        return np.zeros(self.size)


class BrokenBasisPlugin:
    @hookimpl
    def register_bases(self):
        return [BrokenBasis]


def test_covariance_checks_do_not_depend_on_the_installed_bases():
    """A broken basis in the registry fails its own checks, never a covariance's."""
    registry = Registry([BrokenBasisPlugin()])
    assert "broken-frequencies" in registry.names("basis")
    report = check_component(PowerLaw, registry)
    assert any("check_eigenvalues" in k for k in report.passed)
    assert any("check_regularity" in k for k in report.passed)
