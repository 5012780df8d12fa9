"""Fitting the model to data: exact likelihoods, maximum-likelihood estimates, AIC/BIC, reports.

Coefficient paths ``(T+1, K, 3)`` or ``(P, T+1, K, 3)`` observed at known times are fitted
by any registered process with a Gaussian law (:meth:`stochshape.Process.law`) and a
covariance family evaluated on the run's basis. The package knows processes only through
their interface (:meth:`~stochshape.Process.estimable`,
:meth:`~stochshape.Process.path_statistics`, :attr:`~stochshape.Process.amplitude`), so a
third-party process is fitted like a built-in one; see ``docs/fitting.md`` for the
assumptions, what is identifiable and how it is reported.

* :func:`log_likelihood`: the exact log-likelihood at given parameters;
* :func:`fit`: maximum-likelihood estimates, standard errors, ``loglik``, ``aic``, ``bic``
  (:class:`FitResult`);
* :func:`compare_models`: several processes on the same data (:class:`ModelComparison`),
  by default every one :func:`fittable_processes` lists;
* :func:`write_report`: ``fit.json``, ``fit.md`` and a variance plot;
* :func:`encode_sequence`: a sequence of meshes of one connectivity to coefficients;
* :func:`durbin_levinson` and friends: the ``O(n^2)`` Toeplitz solver
  (:mod:`stochshape.toeplitz`), re-exported.

scipy.optimize and matplotlib are imported only when a fit or a plot needs them.
"""

from __future__ import annotations

from ..toeplitz import ToeplitzFactor, durbin_levinson, toeplitz_logdet, toeplitz_solve
from .estimate import FitResult, ModelComparison, compare_models, fit
from .likelihood import ProcessModel, fittable_processes, log_likelihood
from .meshes import EncodedSequence, encode_sequence
from .observations import Observations, as_observations
from .report import write_report

__all__ = [
    "EncodedSequence",
    "FitResult",
    "ModelComparison",
    "Observations",
    "ProcessModel",
    "ToeplitzFactor",
    "as_observations",
    "compare_models",
    "durbin_levinson",
    "encode_sequence",
    "fit",
    "fittable_processes",
    "log_likelihood",
    "toeplitz_logdet",
    "toeplitz_solve",
    "write_report",
]
