"""Numbers as text, for every report and table of eyesim and agents.

A figure that could not be computed (None, NaN, +-inf) is written as ``na`` (``"n/a"`` by
default; a table may ask for ``"-"``). Whole numbers (``int``, ``numpy.integer``) are never
given decimals. The forms in use:

* :func:`fixed`: a fixed number of decimals (``report.md``, ``"0.64"``);
* :func:`spec`: any ``format`` spec (the optimal section of ``report.md``, ``".4g"``);
* :func:`sig`: significant digits, whole numbers from ``10**digits`` on instead of an
  exponent (``ablation.md``; ``exponent=True`` keeps the exponent, ``tune.md``);
* :func:`pm`: mean +- SD (``"3 ± 2.65"``);
* :func:`band`: a band ``(lo, hi)`` as ``"lo-hi"``, or ``"<= hi"`` when it starts at 0.
"""

from __future__ import annotations

import math
import numbers

NA = "n/a"


def missing(x) -> bool:
    """True for None and for a real number that is not finite (NaN, +-inf)."""
    if x is None:
        return True
    if isinstance(x, numbers.Integral):
        return False
    if isinstance(x, numbers.Real):
        return not math.isfinite(x)
    return False


def _whole(x) -> bool:
    return isinstance(x, numbers.Integral)


def fixed(x, digits: int = 2, na: str = NA) -> str:
    """``digits`` decimals; a whole number as it is; ``na`` when missing."""
    if missing(x):
        return na
    if _whole(x):
        return str(int(x))
    return f"{float(x):.{digits}f}"


def spec(x, fmt: str = ".4f", na: str = NA) -> str:
    """``format(x, fmt)``; ``na`` when missing."""
    return na if missing(x) else format(x, fmt)


def sig(x, digits: int = 3, na: str = NA, exponent: bool = False) -> str:
    """``digits`` significant digits; ``na`` when missing.

    A whole number, or anything that is not a real number (a string), is written as it is.
    A float that needs more than ``digits`` digits before the point (from ``10**digits``
    on, or rounding up to it: 999.6 at 3 digits) is written as a whole number instead of
    an exponent, unless ``exponent``.
    """
    if missing(x):
        return na
    if _whole(x) or not isinstance(x, numbers.Real):
        return str(x)
    text = f"{x:.{digits}g}"
    if not exponent and abs(x) >= 1 and "e" in text:
        return f"{x:.0f}"
    return text


def pm(mean, sd, digits: int = 3, na: str = NA) -> str:
    """``"mean ± sd"`` in :func:`sig` form; the mean alone when ``sd`` is missing."""
    if missing(sd):
        return sig(mean, digits, na)
    return f"{sig(mean, digits, na)} ± {sig(sd, digits, na)}"


def band(lo, hi, digits: int | None = None, unit: str = "") -> str:
    """A band as ``"lo-hi unit"``, or ``"<= hi unit"`` when ``lo <= 0``.

    ``digits`` decimals, or the shortest form (``"g"``) for None.
    """
    f = "g" if digits is None else f".{digits}f"
    text = f"<= {hi:{f}}" if lo <= 0 else f"{lo:{f}}-{hi:{f}}"
    return f"{text} {unit}".rstrip()
