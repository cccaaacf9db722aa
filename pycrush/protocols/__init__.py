"""Test protocols: what each stage of a test does, around the shared driver and hooks.

``[protocol].name`` picks one: ``oedometer`` (prepare, consolidate, compress: the paper's
test) or ``single_grain`` (grains crushed one at a time between two plates, for the Weibull
statistics of crushing strength). Every module of this package that defines a
:class:`Protocol` subclass with a ``name`` is registered: a new protocol is one new file
(plus its templates), nothing else to edit.
"""
import importlib
import pkgutil

from .base import Protocol

PROTOCOLS: dict[str, type[Protocol]] = {}
for _module in pkgutil.iter_modules(__path__):
    _mod = importlib.import_module(f"{__name__}.{_module.name}")
    for _obj in vars(_mod).values():
        if isinstance(_obj, type) and issubclass(_obj, Protocol) and _obj.name \
                and _obj.__module__ == _mod.__name__:
            PROTOCOLS[_obj.name] = _obj


def make_protocol(cfg) -> Protocol:
    return PROTOCOLS[cfg.protocol.name](cfg)


__all__ = ["PROTOCOLS", "Protocol", "make_protocol"]
