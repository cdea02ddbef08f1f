"""Reuse of a model evaluation repeated at the same point.

One sampled-control step evaluates the arm at the sample state several times (the control
law, the signal recorder and the first Runge–Kutta stage); :func:`repeat_memo` lets such a
method return its previous result when called again with bit-identical arguments, so the
numbers are exactly those of a fresh evaluation.
"""
from __future__ import annotations

import functools
from typing import Any, Callable, TypeVar

import numpy as np

Method = TypeVar("Method", bound=Callable[..., Any])


def repeat_memo(method: Method) -> Method:
    """Decorate a method of array arguments returning a tuple of arrays.

    The last call's arguments (copied) and outputs (made read-only) are kept on the instance;
    a call whose arguments equal them element for element, with equal shapes, returns the kept
    outputs. Any other call evaluates afresh and replaces them.
    """
    slot = f"_memo_{method.__name__}"

    @functools.wraps(method)
    def wrapper(self: Any, *args: Any) -> Any:
        arrays = tuple(np.asarray(a, dtype=float) for a in args)
        kept = self.__dict__.get(slot)
        if kept is not None and all(a.shape == b.shape and np.array_equal(a, b) for a, b in zip(arrays, kept[0])):
            return kept[1]
        out = method(self, *arrays)
        for value in out:
            value.setflags(write=False)
        object.__setattr__(self, slot, (tuple(a.copy() for a in arrays), out))
        return out

    return wrapper  # type: ignore[return-value]
