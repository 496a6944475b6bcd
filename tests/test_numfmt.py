"""eyesim.numfmt: the one number formatter of every report and table."""

from __future__ import annotations

import math

import numpy as np
import pytest

from eyesim import numfmt


@pytest.mark.parametrize("x", [None, math.nan, math.inf, -math.inf, np.float32("nan"),
                               np.float64("inf")])
def test_a_missing_figure_is_na_in_every_form(x):
    assert numfmt.missing(x)
    assert numfmt.fixed(x) == numfmt.spec(x) == numfmt.sig(x) == "n/a"
    assert numfmt.fixed(x, na="-") == numfmt.sig(x, na="-") == "-"


def test_fixed_gives_decimals_to_floats_only():
    assert numfmt.fixed(0.6449) == "0.64"
    assert numfmt.fixed(np.float64(2.0), 1) == "2.0"
    assert numfmt.fixed(3.0, 0) == "3"
    assert numfmt.fixed(1000) == numfmt.fixed(np.int64(1000)) == "1000"
    assert not numfmt.missing(0) and not numfmt.missing("text")


def test_spec_is_format_with_na():
    assert numfmt.spec(-0.012345) == "-0.0123"
    assert numfmt.spec(12345.678, ".4g") == "1.235e+04"
    assert numfmt.spec(7, ".3f") == "7.000"
    assert numfmt.spec(np.float64(12000.0), "") == "12000.0"


def test_sig_has_no_exponent_from_ten_to_the_digits_on():
    assert numfmt.sig(2.6457513) == "2.65"
    assert numfmt.sig(0.000123456) == "0.000123"
    assert numfmt.sig(1234.5) == "1234"
    assert numfmt.sig(-98765.4) == "-98765"
    assert numfmt.sig(999.6) == "1000"  # rounds up to 10**3: no "1e+03"
    assert numfmt.sig(999.6, exponent=True) == "1e+03"
    assert numfmt.sig(1234.5, exponent=True) == "1.23e+03"
    # whole numbers and text as they are
    assert numfmt.sig(123456) == "123456" and numfmt.sig("abc") == "abc"
    assert numfmt.sig(True) == "True"


def test_mean_plus_minus_sd():
    assert numfmt.pm(3.0, math.sqrt(7.0)) == "3 ± 2.65"
    assert numfmt.pm(0.5, math.nan) == "0.5"
    assert numfmt.pm(math.nan, math.nan) == "n/a"


def test_band_text():
    assert numfmt.band(450.0, 750.0, 0, "deg/s") == "450-750 deg/s"
    assert numfmt.band(0.0, 1.0, 2, "deg axis*angle") == "<= 1.00 deg axis*angle"
    assert numfmt.band(1.3, 1.6) == "1.3-1.6"
    assert numfmt.band(0.0, 2.0) == "<= 2"
