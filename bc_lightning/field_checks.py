"""Range checks of one value, for the ``__post_init__`` of the dataclass that defines it.

A failed check raises :class:`FieldValueError`, which names the field relative to its dataclass
(``sticky_p``). The config schema (:mod:`bc_lightning.config_schema`) puts the config path in
front (``data.protocol.sticky_p``), so the user reads the key they typed.
"""

from __future__ import annotations

import math
import numbers
from typing import Any


class FieldValueError(ValueError):
    """A value outside its range: the field's name, the value, and what it must be."""

    def __init__(self, name: str, value: Any, want: str) -> None:
        self.name, self.value, self.want = name, value, want
        super().__init__(self.message())

    def message(self, prefix: str = "") -> str:
        """The one-line message, the field named ``<prefix><name>``."""
        key = f"{prefix}{self.name}"
        return f"{key}={self.value!r} is invalid; fix: set {key} to {self.want}."


def require_int(name: str, value: Any, lo: int | None = None, *, none_ok: bool = False, hint: str = "") -> None:
    """``value`` is an int >= ``lo`` (or None where ``none_ok``)."""
    if value is None and none_ok:
        return
    # numbers.Integral: numpy's integers count too (a value computed from an array).
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or (lo is not None and value < lo):
        want = "an integer" + (f" >= {lo}" if lo is not None else "") + (" or null" if none_ok else "") + hint
        raise FieldValueError(name, value, want)


def require_float(name: str, value: Any, lo: float, hi: float | None = None, *, lo_open: bool = False,
                  hi_open: bool = False, hint: str = "") -> None:
    """``value`` is a finite number in [lo, hi] (each bound open where asked).

    Infinity is refused: no setting of this project means anything at inf (``model.alpha=inf``
    once passed, and the run died at its first step, blaming the learning rate)."""
    want = (f"a finite number in {'(' if lo_open else '['}{lo}, {'inf' if hi is None else hi}"
            f"{')' if hi_open else ']'}{hint}")
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise FieldValueError(name, value, want)
    v = float(value)
    if not math.isfinite(v) or v < lo or (lo_open and v == lo) or (hi is not None and (v > hi or (hi_open and v == hi))):
        raise FieldValueError(name, value, want)


def require_start_mix(name: str, value: Any) -> None:
    """A start mix: a non-empty list of ``[random_actions >= 0, share >= 1]`` integer pairs."""
    ok = isinstance(value, (list, tuple)) and value and all(
        isinstance(c, (list, tuple)) and len(c) == 2
        and all(isinstance(x, numbers.Integral) and not isinstance(x, bool) for x in c) and c[0] >= 0 and c[1] >= 1
        for c in value)
    if not ok:
        shown = [list(c) if isinstance(c, (list, tuple)) else c for c in value] if isinstance(value, (list, tuple)) else value
        raise FieldValueError(name, shown, "a list of [random_actions >= 0, share >= 1] pairs, for example "
                                           "[[0,4],[75,1],[100,1]]")
