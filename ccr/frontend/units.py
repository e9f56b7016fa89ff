"""Units, compass names, and the ``max`` / ``std`` speed constants of CCRScript.

``sw``, ``hsw`` and ``sd`` are resolved against the scene of the script being recorded at the
moment they take part in arithmetic, so ``from ccr import *`` can export them before any scene
exists; using one before ``scene(...)`` is an error at the user's line.
"""

from __future__ import annotations

import builtins
from collections.abc import Callable
from typing import Any

#: The compass: north points into the scene, angles grow clockwise (east = 90).
COMPASS: dict[str, float] = {
    "north": 0.0,
    "nne": 22.5,
    "northEast": 45.0,
    "ene": 67.5,
    "east": 90.0,
    "ese": 112.5,
    "southEast": 135.0,
    "sse": 157.5,
    "south": 180.0,
    "ssw": 202.5,
    "southWest": 225.0,
    "wsw": 247.5,
    "west": 270.0,
    "wnw": 292.5,
    "northWest": 315.0,
    "nnw": 337.5,
}


class SceneUnit:
    """A length that depends on the declared scene (``sw``, ``hsw``, ``sd``).

    Every arithmetic operation turns it into a plain float, so ``-hsw/2`` or ``sd - 1`` are
    ordinary numbers by the time an instruction sees them.
    """

    __slots__ = ("_describe", "_name", "_resolve")

    def __init__(self, name: str, describe: str, resolve: Callable[[SceneUnit], float]) -> None:
        self._name = name
        self._describe = describe
        self._resolve = resolve

    @property
    def name(self) -> str:
        """The unit's script name."""
        return self._name

    @property
    def meaning(self) -> str:
        """What the unit stands for, in words."""
        return self._describe

    def __float__(self) -> float:
        return self._resolve(self)

    def __int__(self) -> int:
        return int(float(self))

    def __index__(self) -> int:
        raise TypeError(f"{self._name} is a length, not a whole number")

    def __repr__(self) -> str:
        return self._name

    def __add__(self, other: Any) -> Any:
        return float(self) + other

    def __radd__(self, other: Any) -> Any:
        return other + float(self)

    def __sub__(self, other: Any) -> Any:
        return float(self) - other

    def __rsub__(self, other: Any) -> Any:
        return other - float(self)

    def __mul__(self, other: Any) -> Any:
        return float(self) * other

    def __rmul__(self, other: Any) -> Any:
        return other * float(self)

    def __truediv__(self, other: Any) -> Any:
        return float(self) / other

    def __rtruediv__(self, other: Any) -> Any:
        return other / float(self)

    def __floordiv__(self, other: Any) -> Any:
        return float(self) // other

    def __rfloordiv__(self, other: Any) -> Any:
        return other // float(self)

    def __mod__(self, other: Any) -> Any:
        return float(self) % other

    def __rmod__(self, other: Any) -> Any:
        return other % float(self)

    def __pow__(self, other: Any) -> Any:
        return float(self) ** other

    def __rpow__(self, other: Any) -> Any:
        return other ** float(self)

    def __neg__(self) -> float:
        return -float(self)

    def __pos__(self) -> float:
        return float(self)

    def __abs__(self) -> float:
        return abs(float(self))

    def __round__(self, ndigits: int | None = None) -> float:
        return round(float(self), ndigits)

    def __eq__(self, other: object) -> bool:
        if isinstance(other, SceneUnit):
            return float(self) == float(other)
        if isinstance(other, (int, float)):
            return float(self) == other
        return NotImplemented

    def __hash__(self) -> int:
        return hash(self._name)

    def __lt__(self, other: Any) -> bool:
        return bool(float(self) < other)

    def __le__(self, other: Any) -> bool:
        return bool(float(self) <= other)

    def __gt__(self, other: Any) -> bool:
        return bool(float(self) > other)

    def __ge__(self, other: Any) -> bool:
        return bool(float(self) >= other)


class SpeedConstant:
    """``max`` or ``std`` as a speed setting: the type's physical limit or its standard value.

    ``max`` shadows Python's built-in after ``from ccr import *``; calling it with arguments
    still behaves exactly like the built-in, so ``max(a, b)`` keeps working in scripts.
    """

    __slots__ = ("_name",)

    def __init__(self, name: str) -> None:
        self._name = name

    @property
    def name(self) -> str:
        """``"max"`` or ``"std"``."""
        return self._name

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if self._name == "max":
            return builtins.max(*args, **kwargs)
        raise TypeError("std is a speed setting (maxSpeed(std)), not a function")

    def __repr__(self) -> str:
        return self._name


class PathOption:
    """``forward``, ``backward`` or ``smart``: how ``moveTo`` may drive to its pose."""

    __slots__ = ("_name",)

    def __init__(self, name: str) -> None:
        self._name = name

    @property
    def name(self) -> str:
        """The option's script name."""
        return self._name

    def __repr__(self) -> str:
        return self._name


MAX = SpeedConstant("max")
STD = SpeedConstant("std")
FORWARD = PathOption("forward")
BACKWARD = PathOption("backward")
SMART = PathOption("smart")
