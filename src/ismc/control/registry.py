"""The registry of control laws: the one list every caller reads (simulator, step API, CLI,
config serialization, reports).

Adding a law: write its module under `ismc.control.laws` (protocol in
`ismc.control.laws.base`) and add its module path to `LAW_MODULES`. Its registry names and
default parameters come from the module's ``NAMES``; what its ``update`` returns from its
``OUTPUT`` ("acceleration", the default: the pseudo-acceleration u; "velocity": the (v, omega)
set-point) and which robots it runs on from its ``COMMANDS`` (default ("torque", "speed")).

Examples
--------
>>> from ismc.control import registry
>>> registry.law_names()
('pid', 'ismc', 'ismc-sign', ...)
>>> registry.default_law("ismc-sign").switching            # the paper's literal sign() law
'sign'
>>> registry.name_of(registry.default_law("pid")), registry.module_named("ismc").__name__
('pid', 'ismc.control.laws.ismc')
"""
from __future__ import annotations

import importlib
from functools import lru_cache
from types import ModuleType

from ismc.errors import ParameterError

LAW_MODULES = (
    "ismc.control.laws.pid",
    "ismc.control.laws.ismc",
    "ismc.control.laws.kanayama",
    "ismc.control.laws.backstepping",
    "ismc.control.laws.super_twisting",
    "ismc.control.laws.adaptive_ismc",
    "ismc.control.laws.discrete_ismc",
    "ismc.control.laws.discrete_ismc_fast",
    "ismc.control.laws.velocity_pi",
    "ismc.control.laws.velocity_ismc",
)

OUTPUTS = ("acceleration", "velocity")
COMMANDS = ("torque", "speed")


@lru_cache(maxsize=None)
def _tables() -> tuple[dict[str, ModuleType], dict[str, object], dict[type, ModuleType]]:
    by_name: dict[str, ModuleType] = {}
    factories: dict[str, object] = {}
    by_class: dict[type, ModuleType] = {}
    for path in LAW_MODULES:
        mod = importlib.import_module(path)
        if output_of(mod) not in OUTPUTS or not set(commands_of(mod)) <= set(COMMANDS):
            raise RuntimeError(f"{path}: OUTPUT must be one of {OUTPUTS} and COMMANDS a subset of {COMMANDS}")
        by_class[mod.Params] = mod
        for name, factory in mod.NAMES.items():
            if name in by_name:
                raise RuntimeError(f"law name {name!r} registered twice ({by_name[name].__name__}, {path})")
            by_name[name] = mod
            factories[name] = factory
    return by_name, factories, by_class


def output_of(mod: ModuleType) -> str:
    """What a law module's ``update`` returns: "acceleration" (u = (v', omega')) or "velocity"."""
    return getattr(mod, "OUTPUT", "acceleration")


def commands_of(mod: ModuleType) -> tuple[str, ...]:
    """The controller command modes a law module runs with (its ``COMMANDS``)."""
    return tuple(getattr(mod, "COMMANDS", COMMANDS))


def commands(name: str) -> tuple[str, ...]:
    """The command modes of the registered law `name` ("torque", "speed")."""
    return commands_of(module_named(name))


def law_names() -> tuple[str, ...]:
    """Every registered law name, in registry order (the CLI's --controller choices)."""
    return tuple(_tables()[0])


def law_classes() -> tuple[type, ...]:
    """The ``Params`` class of every registered law module, in registry order."""
    return tuple(_tables()[2])


def module_of(params) -> ModuleType:
    """The law module whose ``Params`` `params` is an instance of, or a one-line ParameterError."""
    mod = _tables()[2].get(type(params))
    if mod is None:
        raise ParameterError(f"law must be the parameters of a registered law "
                             f"({', '.join(c.__name__ for c in law_classes())}), got {type(params).__name__}")
    return mod


def module_named(name: str) -> ModuleType:
    """The law module registered under `name`, or a one-line ParameterError listing the names."""
    try:
        return _tables()[0][name]
    except (KeyError, TypeError):
        raise ParameterError(f"controller must be one of {', '.join(law_names())}; got {name!r}") from None


def default_law(name: str):
    """The default parameters registered under `name` (e.g. "ismc" -> the boundary-layer ISMC)."""
    module_named(name)
    return _tables()[1][name]()


def name_of(params) -> str:
    """The registry name of a law's parameters: its ``name`` property, or its module's only name."""
    mod = module_of(params)
    name = getattr(params, "name", None)
    if isinstance(name, str):
        return name
    return next(iter(mod.NAMES))


def law_class(name: str) -> type:
    """The ``Params`` class of the law registered under `name`."""
    return module_named(name).Params
