"""Added mass of a prolate spheroid: Lamb's k-factors.

Used at run time by the torpedo form (its added mass) and by the design generator
(:mod:`hybridauv.vehicle.geometry`) that writes the shipped vehicle files; kept apart from
the generator so that a run does not import it.
"""

from __future__ import annotations

import math

__all__ = ["lamb_k_factors"]


def lamb_k_factors(length: float, diameter: float) -> tuple[float, float, float]:
    """Lamb's added-mass k-factors of a prolate spheroid (Lamb 1932; Imlay 1961).

    With semi-axes a = L/2, b = D/2, eccentricity e = sqrt(1 - (b/a)^2),

        alpha0 = 2 (1 - e^2)/e^3 (1/2 ln((1+e)/(1-e)) - e)
        beta0  = 1/e^2 - (1 - e^2)/(2 e^3) ln((1+e)/(1-e))
        k1 = alpha0/(2 - alpha0)       (surge)
        k2 = beta0/(2 - beta0)         (sway, heave)
        k' = e^4 (beta0 - alpha0) / ((2 - e^2)(2 e^2 - (2 - e^2)(beta0 - alpha0)))  (pitch, yaw)

    as given in Fossen (2021), section 8.4.2 (added mass of a prolate spheroid).

    Parameters
    ----------
    length, diameter : float
        m; length > diameter (prolate).

    Returns
    -------
    (k1, k2, k_prime) : tuple of float
        Dimensionless.
    """
    a = 0.5 * length
    b = 0.5 * diameter
    if not a > b > 0.0:
        raise ValueError(f"prolate spheroid needs length > diameter > 0 (got {length}, {diameter})")
    e = math.sqrt(1.0 - (b / a) ** 2)
    log_term = math.log((1.0 + e) / (1.0 - e))
    alpha0 = 2.0 * (1.0 - e**2) / e**3 * (0.5 * log_term - e)
    beta0 = 1.0 / e**2 - (1.0 - e**2) / (2.0 * e**3) * log_term
    k1 = alpha0 / (2.0 - alpha0)
    k2 = beta0 / (2.0 - beta0)
    d = beta0 - alpha0
    k_prime = e**4 * d / ((2.0 - e**2) * (2.0 * e**2 - (2.0 - e**2) * d))
    return k1, k2, k_prime
