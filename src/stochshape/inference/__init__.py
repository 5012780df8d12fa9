"""Fitting the model to data: exact likelihoods, maximum-likelihood estimates, AIC/BIC, reports.

Coefficient paths ``(T+1, K, 3)`` or ``(P, T+1, K, 3)`` observed at known times are fitted
by a process (``brownian``, ``ou``, ``fbm``) and a covariance family evaluated on the
run's basis; see ``docs/fitting.md`` for the assumptions, what is identifiable and how
it is reported.

* :func:`log_likelihood`: the exact log-likelihood at given parameters;
* :func:`fit`: maximum-likelihood estimates, standard errors, ``loglik``, ``aic``, ``bic``
  (:class:`FitResult`);
* :func:`compare_models`: several processes on the same data (:class:`ModelComparison`);
* :func:`write_report`: ``fit.json``, ``fit.md`` and a variance plot;
* :func:`encode_sequence`: a sequence of meshes of one connectivity to coefficients;
* :mod:`.toeplitz`: the Durbin–Levinson solver behind the fBM likelihood.

scipy.optimize and matplotlib are imported only when a fit or a plot needs them.
"""

from __future__ import annotations

from .estimate import DEFAULT_PROCESSES, FitResult, ModelComparison, compare_models, fit
from .likelihood import LIKELIHOODS, log_likelihood
from .meshes import EncodedSequence, encode_sequence
from .observations import Observations, as_observations
from .report import write_report
from .toeplitz import ToeplitzFactor, durbin_levinson, toeplitz_logdet, toeplitz_solve

__all__ = [
    "DEFAULT_PROCESSES",
    "EncodedSequence",
    "FitResult",
    "LIKELIHOODS",
    "ModelComparison",
    "Observations",
    "ToeplitzFactor",
    "as_observations",
    "compare_models",
    "durbin_levinson",
    "encode_sequence",
    "fit",
    "log_likelihood",
    "toeplitz_logdet",
    "toeplitz_solve",
    "write_report",
]
