"""Any Itô diffusion on the coefficients, integrated by Euler–Maruyama."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from numbers import Real
from typing import Any

import numpy as np

from stochshape import Process, hookimpl
from stochshape.errors import InvalidParameterError, NumericalError
from stochshape.validation import function_parameter, int_parameter

__all__ = ["ItoDiffusion", "resolve_callable", "ou_drift", "ou_diffusion", "OU_THETA", "OU_SIGMA"]

#: Rate and noise scale of the example drift :func:`ou_drift` and diffusion :func:`ou_diffusion`.
OU_THETA = 1.0
OU_SIGMA = 0.5

Field = Callable[[float, np.ndarray], Any]


def ou_drift(t: float, x: np.ndarray) -> np.ndarray:
    """An Ornstein–Uhlenbeck drift towards zero, ``-OU_THETA * x``; ``x (P, K, 3)``."""
    return -OU_THETA * x


def ou_diffusion(t: float, x: np.ndarray) -> float:
    """The constant (additive) diffusion ``OU_SIGMA`` that goes with :func:`ou_drift`."""
    return OU_SIGMA


def resolve_callable(value: Any, name: str) -> Field | float:
    """A drift or diffusion from a callable, a ``"module:function"`` reference or a number.

    A finite number is returned as a float (a constant field); anything else goes through
    :func:`stochshape.validation.function_parameter`. Raises :class:`InvalidParameterError`.
    """
    if isinstance(value, Real) and not isinstance(value, bool):
        if not np.isfinite(float(value)):
            raise InvalidParameterError(f"{name} must be finite, got {value!r}")
        return float(value)
    func = function_parameter(value, name)
    try:
        signature = inspect.signature(func)
    except (TypeError, ValueError):  # builtins and ufuncs without a signature
        return func
    try:
        signature.bind(0.0, np.zeros((1, 1, 3)))
    except TypeError:
        raise InvalidParameterError(
            f"{name}={value!r} must be a function {name}(t, x) of the time and the state (P, K, 3), "
            f"but its signature is {func.__name__ if hasattr(func, '__name__') else 'it'}{signature}"
        ) from None
    return func


class ItoDiffusion(Process):
    """The diffusion ``dx = b(t, x) dt + s(t, x) sqrt(lambda_k) dB`` on all coefficients at once.

    ``x`` is the whole coefficient array of a batch of paths, ``(P, K, 3)``; each entry
    has its own Brownian motion (diagonal noise) scaled by the covariance's
    ``sqrt(lambda_k)``. Integrated by Euler–Maruyama on the output grid, with
    ``substeps`` equal steps inside each output step::

        x <- x + b(t, x) h + s(t, x) * sqrt(lambda_k) * sqrt(h) Z,   h = (t_{i+1} - t_i) / substeps

    Parameters
    ----------
    drift : callable or str
        ``drift(t, x)``: ``t`` a float (the time at the start of the sub-step), ``x`` the
        ``(P, K, 3)`` state; returns an array of shape ``(P, K, 3)`` (anything that
        broadcasts to it, such as a scalar, is accepted). Or a ``"module:function"``
        reference to such a function, the form a config can store.
    diffusion : callable, str or float
        ``diffusion(t, x)``, the same shape rules, multiplying ``sqrt(lambda_k) dB``
        entry by entry; a ``"module:function"`` reference; or a number for additive
        noise (default ``1.0``: the Q-Wiener noise itself).
    substeps : int >= 1
        Euler–Maruyama steps per output step.

    Notes
    -----
    Both fields are kept as given (string, number or callable); only strings and numbers
    can be written to a config. For a path to be independent of the batch it is computed
    in (bit-identical when run alone or in any batch), ``drift`` and ``diffusion`` must
    act on each path ``x[p]`` separately, as the SDE says they do.

    Accuracy (Kloeden & Platen, *Numerical Solution of Stochastic Differential
    Equations*, Springer 1992): for Lipschitz coefficients Euler–Maruyama converges with
    strong order 1/2 (``E|x_h(T) - x(T)| = O(h^{1/2})``), and with strong order 1 when
    the noise is additive (``diffusion`` independent of ``x``); its weak order is 1
    (``|E f(x_h(T)) - E f(x(T))| = O(h)`` for smooth ``f``). The path is not Gaussian in
    general, so :meth:`law` returns ``None``; for a linear drift the exact processes
    (``ou``, ``brownian``) are the better choice.

    ``x(t_0) = x0`` exactly. A path that overflows raises
    :class:`~stochshape.errors.NumericalError` naming the first non-finite time.

    Cost: ``T * substeps`` evaluations of ``drift`` and ``diffusion`` on ``(P, K, 3)``
    arrays and as many normal draws per coefficient and coordinate.
    """

    name = "ito"
    check_params = (
        {"drift": "stochshape_plugins.ito:ou_drift", "diffusion": "stochshape_plugins.ito:ou_diffusion"},
        {"drift": "stochshape_plugins.ito:ou_drift", "diffusion": 0.3, "substeps": 4},
    )
    invalid_params = (
        {"drift": "stochshape_plugins.ito:no_such_function"},
        {"drift": "no_such_module_for_stochshape:f"},
        {"drift": "not a reference"},
        {"drift": 3.0},
        {"drift": "stochshape_plugins.ito:OU_THETA"},
        {"drift": "stochshape_plugins.ito:ou_drift", "diffusion": float("nan")},
        {"drift": "stochshape_plugins.ito:ou_drift", "substeps": 0},
        {"drift": "stochshape_plugins.ito:ou_drift", "substeps": 1.5},
    )

    def __init__(self, *, drift: Field | str, diffusion: Field | str | float = 1.0, substeps: int = 1) -> None:
        if isinstance(drift, Real) and not isinstance(drift, bool):
            raise InvalidParameterError(
                f"drift must be a callable drift(t, x) or a 'module:function' reference, got the number {drift!r}; "
                "for no drift give a function that returns 0"
            )
        int_parameter(substeps, "substeps", low=1)
        self._drift = resolve_callable(drift, "drift")
        self._diffusion = resolve_callable(diffusion, "diffusion")
        self.drift = drift
        self.diffusion = diffusion
        self.substeps = substeps

    def noise_shape(self, times, size):
        return ((len(times) - 1) * int(self.substeps), size, 3)

    def drive(self, x0, times, eigenvalues, noise):
        P = noise.shape[0]
        r = int(self.substeps)
        root = np.sqrt(eigenvalues)[:, None]  # (K, 1)
        paths = np.empty((P, len(times), *x0.shape))
        paths[:, 0] = x0
        x = paths[:, 0].copy()
        for i in range(len(times) - 1):
            h = (times[i + 1] - times[i]) / r
            scale = np.sqrt(h) * root
            for j in range(r):
                t = float(times[i] + j * h)
                b = self._evaluate(self._drift, "drift", t, x)
                s = self._evaluate(self._diffusion, "diffusion", t, x)
                x = x + b * h + s * (scale * noise[:, i * r + j])
            paths[:, i + 1] = x
        finite = np.isfinite(paths).reshape(P, len(times), -1).all(axis=(0, 2))
        if not finite.all():
            bad = int(np.argmin(finite))
            raise NumericalError(
                f"the Euler–Maruyama path of {self.describe()} is not finite from t = {times[bad]!r} on: "
                "take smaller steps (more steps or substeps) or check the drift and diffusion"
            )
        return paths

    @staticmethod
    def _evaluate(field: Field | float, name: str, t: float, x: np.ndarray) -> np.ndarray | float:
        if not callable(field):
            return field
        value = np.asarray(field(t, x), dtype=np.float64)
        try:
            fits = np.broadcast_shapes(value.shape, x.shape) == x.shape
        except ValueError:
            fits = False
        if not fits:
            raise InvalidParameterError(
                f"{name}(t, x) returned shape {value.shape}, which does not broadcast to the state's shape "
                f"{x.shape}; return an array of the shape of x (P, K, 3), or a scalar"
            )
        return value


@hookimpl
def register_processes():
    return [ItoDiffusion]
