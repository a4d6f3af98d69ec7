"""A module imported on first attribute access: keeps diffrax (and optimistix, lineax) out of
a process that only runs fixed-step programs loaded from the compile cache."""

from __future__ import annotations

import importlib
import types


class LazyModule(types.ModuleType):
    """Stands for module `name` and imports it when an attribute is first read."""

    def __init__(self, name: str):
        super().__init__(name)
        self.__dict__["_lazy_name"] = name

    def __getattr__(self, attr: str):
        module = importlib.import_module(self.__dict__["_lazy_name"])
        return getattr(module, attr)

    def __repr__(self) -> str:
        return f"<lazy module {self.__dict__['_lazy_name']!r}>"
