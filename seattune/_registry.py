"""A registry of component classes by name (controllers, absorbers): one definition of how a
plug-in is registered and looked up, so each component kind keeps only its contract."""

from __future__ import annotations

from typing import Generic, TypeVar

from seattune.errors import InputError

C = TypeVar("C")


class Registry(dict, Generic[C]):
    """name -> component class. ``kind`` names the component in messages ("controller")."""

    def __init__(self, kind: str):
        super().__init__()
        self.kind = kind

    def register(self, cls: type[C]) -> type[C]:
        """Class decorator: check the declaration (``cls.check()``) and add the class under its
        ``name``; a second class of the same name is a programming error (ValueError)."""
        cls.check()
        if cls.name in self and self[cls.name] is not cls:
            raise ValueError(f"{self.kind} {cls.name!r} registered twice")
        self[cls.name] = cls
        return cls

    def instance(self, name: str, where: str) -> C:
        """An instance of the registered class ``name``, or an InputError at ``where`` naming
        the choices."""
        try:
            return self[name]()
        except (KeyError, TypeError):
            raise InputError(where, f"{name!r}: expected one of {sorted(self)}") from None
