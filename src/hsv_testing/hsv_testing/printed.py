"""Computed values against printed ones (a paper's, a note's, the README's): a value agrees with
a number printed as text when it rounds to it, i.e. lies within half a unit of its last digit.

:func:`assert_printed` is the check; :data:`DISTURBED_A4` holds the printed check values that
the tests of more than one package compare with.
"""
from __future__ import annotations

from collections.abc import Iterable
from decimal import Decimal

__all__ = ['PRINTED_SLACK', 'half_unit', 'assert_printed', 'assert_all_printed', 'DISTURBED_A4']

# Half a unit of the last printed digit is itself rounded when converted from decimal.
PRINTED_SLACK = 1e-9

# b0 = a4 [1/s²] of the design schedule of the scenario 'disturbed' (the nominal vehicle flown
# from the design condition) at its feature times 0, 35, 45, 55, 75, 100 and 150 s, printed
# with 4 decimals (the 100 s value, 2.09124 here, is quoted as 2.0913 in the issue text that
# first gave these).
DISTURBED_A4 = ('2.8166', '2.4400', '2.0703', '1.7366', '1.4569', '2.0912', '3.3101')


def half_unit(text: str) -> float:
    """Half a unit in the last printed digit of a number written as text."""
    return 0.5 * 10.0 ** Decimal(text).as_tuple().exponent


def assert_printed(value: float, text: str) -> None:
    """``value`` rounds to the printed ``text`` (within half a unit of its last digit)."""
    assert abs(value - float(text)) <= half_unit(text) * (1 + PRINTED_SLACK), (value, text)


def assert_all_printed(values: Iterable[float], texts: Iterable[str]) -> None:
    """:func:`assert_printed` element by element; the two have the same length."""
    values, texts = list(values), list(texts)
    assert len(values) == len(texts), (values, texts)
    for value, text in zip(values, texts):
        assert_printed(value, text)
