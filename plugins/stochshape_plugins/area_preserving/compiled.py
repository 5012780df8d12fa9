"""The vertex moves of :func:`.local.newton_moves` in one compiled loop (numba, the ``fast`` extra).

Speed only: the numpy path of :func:`.local.newton_moves` states the maths. This loop visits the
independent vertices one after the other, each with its own halvings and doublings, instead of
moving them all at once as array operations; a vertex reads only its neighbours, which do not
move, so the order of the visits does not matter. Each number is made by the formulas of
:func:`.energy.corner_terms` and :func:`.local.newton_moves`, operation by operation in the order
numpy evaluates them (no fast-math), so the map is the numpy path's bit for bit where numpy's
``arctan2`` is the C library's (as on x86-64 without AVX-512) and its ``einsum`` adds as here.
Two orders are numpy's own: its row-wise ``einsum`` over three columns adds ``(x0 y0 + x2 y2) +
x1 y1`` (the test checks it first), and :func:`.energy._dot`
adds ``(x0 y0 + x1 y1) + x2 y2``; sums over a vertex's triangles run in their order from 0, as
``numpy.bincount`` does. ``tests/test_area_preserving.py`` compares the two paths on moves with
and without folded triangles, for both energies.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .energy import HEIGHT_FLOOR, MIN_DET
from .local import ARMIJO, GROW_RATIO, MAX_EXTENSIONS, MAX_HALVINGS, STEP_CAP

__all__ = ["newton_kernel"]


try:
    import numba
except ImportError:  # the numpy path of .local.newton_moves runs instead
    numba = None


def newton_kernel() -> Callable[..., int] | None:
    """The compiled :func:`.local.newton_moves` (compiled once, cached on disk), or ``None`` without numba.

    Its arguments: ``pos (V, 3)`` (updated in place), ``verts (n,)``, the rings' ``bounds
    (n + 1,)`` (vertex ``i``'s triangles are rows ``bounds[i]:bounds[i + 1]``), ``ia, ib (m,)``,
    ``t, w (m,)`` (target measures and weights), ``cot (m, 3)``, then ``solid`` (the energy's
    kind), ``guard``, ``conformal`` and ``iterations``; it returns the moves accepted.
    """
    return _kernel if numba is not None else None


if numba is not None:
    def _jit(fn: Callable) -> Callable:
        """Compiled without fast-math, cached on disk where numba finds a writable place (else per process)."""
        options = {"boundscheck": False, "nogil": True, "error_model": "numpy"}
        try:
            return numba.njit(cache=True, **options)(fn)
        except RuntimeError:  # no writable cache: neither beside this file nor in the user's cache folder
            return numba.njit(**options)(fn)


    @_jit
    def _npmin(x, y):  # pragma: no cover - compiled; numpy.minimum: a NaN wins
        if x != x:
            return x
        if y != y:
            return y
        return x if x <= y else y

    @_jit
    def _npmax(x, y):  # pragma: no cover - compiled; numpy.maximum: a NaN wins
        if x != x:
            return x
        if y != y:
            return y
        return x if x >= y else y

    @_jit
    def _chi(x):  # pragma: no cover - compiled
        return 0.5 * (x + 1.0 / x) - 1.0

    @_jit
    def _terms(q, a, b, t, w, c0, c1, c2, solid, guard, conformal, gradient, g, hc, hv):  # pragma: no cover
        """One triangle of corner_terms: returns (energy, iso, number of Hessian terms).

        With ``gradient``, ``g (3)`` gets the gradient and ``hc (4)``, ``hv (4, 3)`` the Hessian
        terms, in the order of ``CornerTerms.hess``; an invalid triangle has energy ``inf`` and no
        terms.
        """
        axb0 = a[1] * b[2] - a[2] * b[1]
        axb1 = a[2] * b[0] - a[0] * b[2]
        axb2 = a[0] * b[1] - a[1] * b[0]
        det = (q[0] * axb0 + q[1] * axb1) + q[2] * axb2
        if not det > MIN_DET:
            return np.inf, 0.0, 0
        ab_dot = (a[0] * b[0] + a[1] * b[1]) + a[2] * b[2]
        pa0, pa1, pa2 = a[0] - q[0], a[1] - q[1], a[2] - q[2]
        pb0, pb1, pb2 = b[0] - q[0], b[1] - q[1], b[2] - q[2]
        n0 = pa1 * pb2 - pa2 * pb1
        n1 = pa2 * pb0 - pa0 * pb2
        n2 = pa0 * pb1 - pa1 * pb0
        twice = np.sqrt((n0 * n0 + n1 * n1) + n2 * n2)
        area = 0.5 * twice
        qa = (q[0] * a[0] + q[1] * a[1]) + q[2] * a[2]
        bq = (b[0] * q[0] + b[1] * q[1]) + b[2] * q[2]
        den = ((1.0 + qa) + ab_dot) + bq
        omega = 2.0 * np.arctan2(det, den)
        if solid:
            x1 = omega / t
            x2 = 0.0
        else:
            x1 = area / t
            x2 = omega / area
        e = _chi(x1)
        if not solid:
            e = e + guard * _chi(x2)
        height = _npmin(det / twice / HEIGHT_FLOOR, 1.0)
        e = e + _chi(height)
        mips = 0.0
        if conformal > 0:
            ab0, ab1, ab2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
            opposite = c0 * ((ab0 * ab0 + ab1 * ab1) + ab2 * ab2)
            mips = ((opposite + c1 * ((pb0 * pb0 + pb1 * pb1) + pb2 * pb2))
                    + c2 * ((pa0 * pa0 + pa1 * pa1) + pa2 * pa2)) / (4.0 * area)
            e = e + conformal * (mips - 1.0)
        value = w * e
        if not gradient:
            return value, 0.0, 0
        ab0, ab1, ab2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
        nh0, nh1, nh2 = n0 / twice, n1 / twice, n2 / twice
        la0 = (nh1 * ab2 - nh2 * ab1) / twice  # grad log A
        la1 = (nh2 * ab0 - nh0 * ab2) / twice
        la2 = (nh0 * ab1 - nh1 * ab0) / twice
        r = 2.0 / (den * den + det * det)
        lo0 = (r * (den * axb0 - det * (a[0] + b[0]))) / omega
        lo1 = (r * (den * axb1 - det * (a[1] + b[1]))) / omega
        lo2 = (r * (den * axb2 - det * (a[2] + b[2]))) / omega
        s1, h1 = 0.5 * (x1 - 1.0 / x1), 0.5 * (x1 + 1.0 / x1)
        if solid:
            k1 = w * s1
            g[0], g[1], g[2] = k1 * lo0, k1 * lo1, k1 * lo2
            hc[0] = w * h1
            hv[0, 0], hv[0, 1], hv[0, 2] = lo0, lo1, lo2
            k = 1
        else:
            lr0, lr1, lr2 = lo0 - la0, lo1 - la1, lo2 - la2
            s2, h2 = 0.5 * (x2 - 1.0 / x2), 0.5 * (x2 + 1.0 / x2)
            k1, k2 = w * s1, (guard * w) * s2
            g[0], g[1], g[2] = k1 * la0 + k2 * lr0, k1 * la1 + k2 * lr1, k1 * la2 + k2 * lr2
            hc[0] = w * h1
            hv[0, 0], hv[0, 1], hv[0, 2] = la0, la1, la2
            hc[1] = (guard * w) * h2
            hv[1, 0], hv[1, 1], hv[1, 2] = lr0, lr1, lr2
            k = 2
        lh0, lh1, lh2 = axb0 / det - la0, axb1 / det - la1, axb2 / det - la2  # grad log h
        low = height < 1.0
        sh = 0.5 * (height - 1.0 / height) if low else 0.0
        hh = 0.5 * (height + 1.0 / height) if low else 0.0
        kh = w * sh
        g[0], g[1], g[2] = g[0] + kh * lh0, g[1] + kh * lh1, g[2] + kh * lh2
        hc[k] = w * hh
        hv[k, 0], hv[k, 1], hv[k, 2] = lh0, lh1, lh2
        k += 1
        iso = 0.0
        if conformal > 0:
            cw = conformal * w
            kc, km = cw / (2.0 * area), cw * mips
            g[0] = (g[0] - kc * (c1 * pb0 + c2 * pa0)) - km * la0
            g[1] = (g[1] - kc * (c1 * pb1 + c2 * pa1)) - km * la1
            g[2] = (g[2] - kc * (c1 * pb2 + c2 * pa2)) - km * la2
            hc[k] = km
            hv[k, 0], hv[k, 1], hv[k, 2] = la0, la1, la2
            k += 1
            iso = cw * (c1 + c2) / (2.0 * area)
        return value, iso, k

    @_jit
    def _edot(x, y):  # pragma: no cover - compiled; numpy's einsum("ij,ij->i") on one row
        return (x[0] * y[0] + x[2] * y[2]) + x[1] * y[1]

    @_jit
    def _unit_into(x, out):  # pragma: no cover - compiled; local.unit on one row
        s = np.sqrt(_edot(x, x))
        out[0], out[1], out[2] = x[0] / s, x[1] / s, x[2] / s

    @_jit
    def _trial_energy(pos, ia, ib, t, w, cot, r0, r1, q, solid, guard, conformal, g, hc, hv):  # pragma: no cover
        e = 0.0
        for r in range(r0, r1):
            val, _iso, _k = _terms(q, pos[ia[r]], pos[ib[r]], t[r], w[r], cot[r, 0], cot[r, 1], cot[r, 2],
                                  solid, guard, conformal, False, g, hc, hv)
            e += val
        return e

    @_jit
    def _kernel(pos, verts, bounds, ia, ib, t, w, cot, solid, guard, conformal, iterations):  # pragma: no cover
        g = np.empty(3)
        hc = np.empty(4)
        hv = np.empty((4, 3))
        sxx = np.empty(4)
        sxy = np.empty(4)
        syy = np.empty(4)
        p0 = np.empty(3)
        e1 = np.empty(3)
        e2 = np.empty(3)
        d = np.empty(3)
        x = np.empty(3)
        q = np.empty(3)
        accepted = 0
        for i in range(len(verts)):
            v = verts[i]
            r0, r1 = bounds[i], bounds[i + 1]
            for _it in range(iterations):
                p0[0], p0[1], p0[2] = pos[v, 0], pos[v, 1], pos[v, 2]
                # the tangent frame: the axis least aligned with p0, made orthogonal to it
                k = 0
                if abs(p0[1]) < abs(p0[k]):
                    k = 1
                if abs(p0[2]) < abs(p0[k]):
                    k = 2
                pk = -p0[k]
                x[0], x[1], x[2] = pk * p0[0], pk * p0[1], pk * p0[2]
                x[k] += 1.0
                _unit_into(x, e1)
                e2[0] = p0[1] * e1[2] - p0[2] * e1[1]
                e2[1] = p0[2] * e1[0] - p0[0] * e1[2]
                e2[2] = p0[0] * e1[1] - p0[1] * e1[0]
                e0 = 0.0
                gx = 0.0
                gy = 0.0
                iso = 0.0
                nterms = 0
                reach = 0.0
                for j in range(4):
                    sxx[j] = 0.0
                    sxy[j] = 0.0
                    syy[j] = 0.0
                for r in range(r0, r1):
                    a, b = pos[ia[r]], pos[ib[r]]
                    for c in range(3):
                        x[c] = a[c] - p0[c]
                    ra = _edot(x, x)
                    for c in range(3):
                        x[c] = b[c] - p0[c]
                    rr = np.sqrt(_npmax(ra, _edot(x, x)))
                    reach = rr if r == r0 else _npmax(reach, rr)
                    val, iso_r, kk = _terms(p0, a, b, t[r], w[r], cot[r, 0], cot[r, 1], cot[r, 2],
                                           solid, guard, conformal, True, g, hc, hv)
                    e0 += val
                    if kk == 0:  # a folded triangle: infinite energy, no derivatives
                        continue
                    nterms = kk
                    iso += iso_r
                    gx += _edot(g, e1)
                    gy += _edot(g, e2)
                    for j in range(kk):
                        vx = _edot(hv[j], e1)
                        vy = _edot(hv[j], e2)
                        sxx[j] += hc[j] * vx * vx
                        sxy[j] += hc[j] * vx * vy
                        syy[j] += hc[j] * vy * vy
                hxx = iso
                hxy = 0.0
                hyy = iso
                for j in range(nterms):
                    hxx += sxx[j]
                    hxy += sxy[j]
                    hyy += syy[j]
                damp = 1e-9 * (hxx + hyy) + 1e-300
                hxx += damp
                hyy += damp
                dethess = hxx * hyy - hxy * hxy
                dx = -(hyy * gx - hxy * gy) / dethess
                dy = -(hxx * gy - hxy * gx) / dethess
                slope = gx * dx + gy * dy  # negative for a descent step
                for c in range(3):
                    d[c] = dx * e1[c] + dy * e2[c]
                length = np.sqrt(_edot(d, d))
                cap = STEP_CAP * reach
                scale = _npmin(1.0, cap / _npmax(length, 1e-300))
                for c in range(3):
                    d[c] *= scale
                slope *= scale
                dlen = length * scale
                step = 1.0
                # a vertex whose energy is already infinite may take any step to a valid point
                active = (np.isfinite(slope) and slope < 0) or not np.isfinite(e0)
                done = False
                best = e0
                for _h in range(MAX_HALVINGS):
                    if not active:
                        break
                    for c in range(3):
                        x[c] = p0[c] + step * d[c]
                    _unit_into(x, q)
                    e_new = _trial_energy(pos, ia, ib, t, w, cot, r0, r1, q, solid, guard, conformal, g, hc, hv)
                    if np.isfinite(e_new) and ((e_new <= e0 + ARMIJO * step * slope) or not np.isfinite(e0)):
                        best = e_new
                        done = True
                        active = False
                    else:
                        step *= 0.5
                grow = done and step >= 1.0 and e0 - best > -GROW_RATIO * slope
                for _g in range(MAX_EXTENSIONS):
                    grow = grow and 2.0 * step * dlen <= cap
                    if not grow:
                        break
                    step2 = 2.0 * step
                    for c in range(3):
                        x[c] = p0[c] + step2 * d[c]
                    _unit_into(x, q)
                    e_new = _trial_energy(pos, ia, ib, t, w, cot, r0, r1, q, solid, guard, conformal, g, hc, hv)
                    grow = np.isfinite(e_new) and e_new < best
                    if grow:
                        step = step2
                        best = e_new
                if done:
                    for c in range(3):
                        x[c] = p0[c] + step * d[c]
                    _unit_into(x, q)
                    pos[v, 0], pos[v, 1], pos[v, 2] = q[0], q[1], q[2]
                    accepted += 1
        return accepted
