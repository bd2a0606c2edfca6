"""FPCA of a CSV of sampled curves as a plain, JSON-ready report (backs ``fpca fda CSV ... --json``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from fpca.errors import InputError
from fpca.functional.bspline import BSplineBasis
from fpca.functional.fpca import fit_fpca_from_samples
from fpca.io.curves_csv import read_curves_csv

DEFAULT_GRID = 101


def fda_report(
    csv_path: str | Path,
    domain: tuple[float, float],
    n_basis: int,
    order: int = 4,
    lam: float | None = None,
    gcv: bool = False,
    components: int = 4,
    grid: int = DEFAULT_GRID,
) -> dict[str, Any]:
    """Smooth the curves of ``csv_path`` onto a B-spline basis and run functional PCA.

    Parameters
    ----------
    csv_path : str or Path
        Curves CSV (see ``fpca.io.curves_csv``): time column, then one column per curve.
    domain : (a, b)
        Basis domain, in the file's time unit; must contain every sample time.
    n_basis, order : int
        B-spline basis size and order (4: cubic), uniform knots.
    lam : float or None
        Smoothing parameter (penalty on the 2nd derivative). None chooses it by GCV.
    gcv : bool
        Ask for GCV explicitly; cannot be combined with ``lam``.
    components : int
        Number of harmonics K.
    grid : int
        Number G of equally spaced points (ends included) over ``domain`` for the curves in the report.

    Returns
    -------
    dict of plain lists and numbers
        ``explained_variance_ratio`` (K), ``eigenvalues`` (K), ``grid`` (G), ``mean`` (G),
        ``harmonics`` (K x G), ``scores`` (N x K), ``names`` (N), ``lam``, ``lam_by_gcv`` (bool),
        ``df`` (degrees of freedom of the smoother), ``n_basis``, ``order``, ``domain``, ``n_samples``,
        ``n_curves``, ``source``.
    """
    if gcv and lam is not None:
        raise InputError("give either a smoothing parameter or GCV, not both", field="lam")
    if isinstance(grid, bool) or not isinstance(grid, int) or grid < 2:
        raise InputError(f"grid must be an integer >= 2, got {grid!r}", field="grid")
    t, Y, names = read_curves_csv(csv_path)
    basis = BSplineBasis(n_basis=n_basis, domain=_check_domain(domain), order=order)
    a, b = basis.domain
    if t[0] < a or t[-1] > b:
        raise InputError(
            f"sample times span [{t[0]:g}, {t[-1]:g}], outside the domain [{a:g}, {b:g}]",
            source=csv_path,
            field="domain",
        )
    fpca, fd = fit_fpca_from_samples(t, Y, basis, lam, components)
    points = np.linspace(a, b, grid)
    return {
        "source": str(csv_path),
        "names": list(names),
        "n_samples": int(t.size),
        "n_curves": int(Y.shape[1]),
        "domain": [a, b],
        "n_basis": basis.n_basis,
        "order": basis.order,
        "lam": fd.lam,
        "lam_by_gcv": lam is None,
        "df": fd.df,
        "explained_variance_ratio": fpca.explained_variance_ratio_.tolist(),
        "eigenvalues": fpca.eigenvalues_.tolist(),
        "grid": points.tolist(),
        "mean": fpca.mean_function().evaluate(points)[:, 0].tolist(),
        "harmonics": fpca.harmonic_functions().evaluate(points).T.tolist(),
        "scores": fpca.scores_.tolist(),
    }


def _check_domain(domain: tuple[float, float]) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in domain)
    except (TypeError, ValueError) as exc:
        raise InputError(f"domain must be two numbers A B, got {domain!r}", field="domain") from exc
    return a, b
