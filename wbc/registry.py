"""Types registered by name: solvers, task types and constraint types.

One mechanism for all three: a class decorator that refuses a name taken by another
class, names listed in the order they were registered, and an `UnknownNameError`
listing them for a name that is not there.

``{"type": NAME, **constructor arguments}`` builds the type registered as NAME; this is
how `Stack.from_dict` reads tasks and constraints from a parsed TOML/YAML file.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from wbc.exceptions import InvalidParameterError, UnknownNameError

T = TypeVar("T", bound=type)


class TypeRegistry:
    """Subclasses of `base` by name.

    Args:
        kind: what the names name, for messages ("task type", "constraint type").
        base: the class every registered type must derive from.
        attr: if given, each registered class gets its name in this class attribute.
    """

    def __init__(self, kind: str, base: type, attr: str | None = None) -> None:
        self.kind, self.base, self.attr = kind, base, attr
        self._types: dict[str, type] = {}

    def register(self, type_name: str) -> Callable[[T], T]:
        """Class decorator registering a subclass of `base` under `type_name`."""

        def decorate(cls: T) -> T:
            if not (isinstance(cls, type) and issubclass(cls, self.base)):
                raise InvalidParameterError(
                    f"registering {type_name!r} needs a {self.base.__name__} subclass"
                )
            known = self._types.get(type_name)
            if known is not None and known is not cls:
                raise InvalidParameterError(
                    f"{self.kind} {type_name!r} is already registered to {known.__qualname__}"
                )
            self._types[type_name] = cls
            if self.attr is not None:
                setattr(cls, self.attr, type_name)
            return cls

        return decorate

    def names(self, sort: bool = True) -> list[str]:
        """The registered names, sorted (or in the order they were registered)."""
        return sorted(self._types) if sort else list(self._types)

    def get(self, type_name: str) -> type:
        """The class registered as `type_name` (UnknownNameError lists the names)."""
        try:
            return self._types[type_name]
        except (KeyError, TypeError):
            raise UnknownNameError(self.kind, str(type_name), self.names()) from None

    def build(self, spec: Mapping[str, Any]) -> Any:
        """An instance from ``{"type": ..., **constructor arguments}``."""
        spec = dict(spec)
        type_name = spec.pop("type", None)
        if type_name not in self._types:
            raise UnknownNameError(self.kind, str(type_name), self.names())
        try:
            return self._types[type_name](**spec)
        except TypeError as exc:  # wrong or missing keyword: say which entry
            raise InvalidParameterError(f"{self.kind} {type_name!r}: {exc}") from None
