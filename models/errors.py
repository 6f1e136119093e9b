"""The error raised for bad input to the models, naming the input, its value and the valid range."""

from __future__ import annotations


class ParameterError(ValueError):
    """A parameter outside its valid range, or a shape that cannot be built from it."""

    def __init__(self, name: str, value, valid: str, why: str = ""):
        self.name, self.value, self.valid = name, value, valid
        msg = f"{name} = {value!r} is invalid; valid range: {valid}"
        super().__init__(f"{msg} ({why})" if why else msg)


def check_range(name: str, value: float, lo: float, hi: float, *, lo_open=False, hi_open=False) -> float:
    """Return `value` if it lies in the interval, else raise ParameterError naming it."""
    ok_lo = value > lo if lo_open else value >= lo
    ok_hi = value < hi if hi_open else value <= hi
    if not (ok_lo and ok_hi):
        interval = f"{'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"
        raise ParameterError(name, value, interval)
    return value
