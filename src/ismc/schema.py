"""Configuration types checked by a library (pydantic v2), not by hand.

Every parameter class of ismc (the robot, the plant's layers, the laws' ``Params``, the
controller, the references, the plant, the simulation config) is declared with `params`:

    from ismc.schema import Positive, params

    @params
    class Friction:
        coulomb_right: NonNegative = 0.0   # tau_c [N m]
        ...

`params` makes the class a frozen, keyword-only standard dataclass (``dataclasses.fields``,
``replace``, ``asdict`` and ``is_dataclass`` work as before) whose constructor is a compiled
pydantic-core validator in strict mode: no strings or bools for numbers, no floats for integers
(except integral ones such as 5850.0), no NaN or inf unless the type says so, no unknown
keyword, ranges from the annotations. ``dataclasses.replace`` goes through the same constructor,
so a varied value is checked like any other. A failure is one `ParameterError` line naming
the class and the field, the value and what is allowed:

    RobotParams.mass must be in (0, inf), got '3.6'

A plain ``float`` annotation already means "a finite number" and ``int`` "an integer", so a new
law or layer adopts all this by replacing ``@dataclass(frozen=True, kw_only=True)`` with
``@params``; its ranges go in the annotations (``Positive``, ``NonNegative``, ``Count(lo,
hi)``, ``Literal[...]``), cross-field checks stay in ``__post_init__`` (raise
`ParameterError`, ideally with `field_error`, which runs after the fields are checked).

`build` is the one reader of plain data (``SimulationConfig.from_dict``, experiment files): a
dict becomes the class through the same constructor, nested dicts the field's class, and a
field marked `Tagged` (a law, a reference) picks its class by the dict's ``name``. Errors then
name the path from the root (``plant.robot.mass``) and carry it in ``ParameterError.path``, so
a file reader can point at the line.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from collections.abc import Callable, Mapping
from typing import Annotated, Any, Literal

import annotated_types as at
import numpy as np
from pydantic import BeforeValidator, ConfigDict, Field, ValidationError
from pydantic_core import ArgsKwargs
from pydantic.dataclasses import dataclass as _pydantic_dataclass

from ismc.errors import ParameterError, UnknownFieldError, fmt_value

__all__ = ["params", "build", "to_data", "field_error", "Tagged", "Allowed", "Field", "Finite", "Positive",
           "NonNegative", "PositiveOrInf", "NonNegativeOrInf", "Count", "Pair", "Triple"]

#: strict: no str/bool -> number coercion; forbid: unknown keywords are errors; allow_inf_nan
#: False: a float field is finite unless its type says otherwise; revalidate_instances "never":
#: a nested dataclass instance was checked when it was built, so a Plant made of 7 layers costs
#: 7 isinstance checks, not 7 re-validations (campaigns build ~20 000 of them).
CONFIG = ConfigDict(strict=True, extra="forbid", allow_inf_nan=False, arbitrary_types_allowed=True,
                    revalidate_instances="never")


class Allowed(str):
    """Annotation marker: what a field accepts, as the error message says it ("in (0, inf)")."""


@dataclasses.dataclass(frozen=True)
class Tagged:
    """Annotation marker of a polymorphic field (a law, a reference): in plain data it is a
    dict whose ``name`` entry `resolve` turns into the class to build (or raises
    ParameterError); `name_of` gives the name of an instance for `to_data`."""

    resolve: Callable[[str], type]
    name_of: Callable[[Any], str]
    what: str   # what the field holds, as messages name it ("law", "reference")


def _integral(v):
    # 5850.0 from a JSON or TOML file is the count 5850; 5850.5, "5850" and True are not
    if isinstance(v, float) and v.is_integer():
        return int(v)
    if type(v).__module__ == "numpy" and hasattr(v, "dtype") and v.dtype.kind in "iu":
        return int(v)
    return v


def _as_tuple(v):
    return tuple(v) if isinstance(v, list) else v


Finite = Annotated[float, Allowed("a finite number")]
Positive = Annotated[float, Field(gt=0), Allowed("in (0, inf)")]
NonNegative = Annotated[float, Field(ge=0), Allowed("in [0, inf)")]
PositiveOrInf = Annotated[float, Field(gt=0, allow_inf_nan=True), Allowed("in (0, inf]")]
NonNegativeOrInf = Annotated[float, Field(ge=0, allow_inf_nan=True), Allowed("in [0, inf]")]
Pair = Annotated[tuple[float, float], BeforeValidator(_as_tuple), Allowed("2 finite numbers")]
Triple = Annotated[tuple[float, float, float], BeforeValidator(_as_tuple), Allowed("3 finite numbers")]


def Count(lo: int, hi: int):  # noqa: N802 - reads as a type in annotations
    """An integer in [lo, hi] (integral floats such as 5850.0 are taken as integers)."""
    return Annotated[int, BeforeValidator(_integral), Field(ge=lo, le=hi),
                     Allowed(f"an integer in [{lo}, {hi}]")]


# --------------------------------------------------------------------------- describing a field

def _describe(tp) -> str:
    """What a type accepts, in words (for the error message)."""
    origin = typing.get_origin(tp)
    if origin is Annotated:
        base, *meta = typing.get_args(tp)
        for m in meta:
            if isinstance(m, Allowed):
                return str(m)
        return _describe(base)
    if origin is dict:
        return "a table of " + _describe(typing.get_args(tp)[1]) if typing.get_args(tp) else "a table"
    if origin is Literal:
        return "one of " + ", ".join(str(a) for a in typing.get_args(tp))
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        text = " or ".join(_describe(a) for a in args)
        return text + " or None" if len(args) < len(typing.get_args(tp)) else text
    if tp is float:
        return "a finite number"
    if tp is bool:
        return "true or false"
    if tp is int:
        return "an integer"
    if tp is str:
        return "a string"
    if tp in (object, Any):
        return "any value"
    if isinstance(tp, type):
        return f"a {tp.__name__}"
    return str(tp)


def _bounds_text(info) -> str | None:
    """The allowed range of a pydantic FieldInfo whose annotation was stripped of its metadata."""
    for m in info.metadata:
        if isinstance(m, Allowed):
            return str(m)
    lo = hi = None
    lo_open = hi_open = False
    for m in info.metadata:
        if isinstance(m, at.Gt):
            lo, lo_open = m.gt, True
        elif isinstance(m, at.Ge):
            lo = m.ge
        elif isinstance(m, at.Lt):
            hi, hi_open = m.lt, True
        elif isinstance(m, at.Le):
            hi = m.le
    if lo is None and hi is None:
        return None
    a = f"{'(' if lo_open or lo is None else '['}{'-inf' if lo is None else fmt_value(lo)}"
    b = f"{'inf' if hi is None else fmt_value(hi)}{')' if hi_open or hi is None else ']'}"
    return f"in {a}, {b}"


def _allowed(cls, name: str) -> str:
    info = cls.__pydantic_fields__.get(name)
    if info is None:
        return "a valid value"
    text = _bounds_text(info)
    if text is not None:
        return text
    return _describe(info.annotation)


def _field_type(cls, name: str):
    return typing.get_type_hints(cls, include_extras=True).get(name)


# --------------------------------------------------------------------------- errors

def field_error(cls_or_obj, field: str, detail: str) -> ParameterError:
    """A ParameterError about `field` of a parameter class: "Class.field detail"."""
    cls = cls_or_obj if isinstance(cls_or_obj, type) else type(cls_or_obj)
    return ParameterError(f"{cls.__name__}.{field} {detail}", path=(field,), detail=detail,
                          owner=cls.__name__)


def _one_line(cls, exc: ValidationError, kwargs: dict) -> ParameterError:
    errors = exc.errors(include_url=False)
    e = errors[0]
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    loc = tuple(e["loc"])
    kind = e["type"]
    original = (e.get("ctx") or {}).get("error")
    if kind in ("value_error", "assertion_error") and isinstance(original, ParameterError):
        return original  # a cross-field check of __post_init__: already one line
    names = [f.name for f in dataclasses.fields(cls)]
    if kind == "unexpected_keyword_argument":
        return UnknownFieldError(f"{cls.__name__} has no field {loc[0]!r}; its fields are {', '.join(names)}",
                                 path=(str(loc[0]),), detail="is not a field", owner=cls.__name__)
    if kind == "unexpected_positional_argument":
        return UnknownFieldError(f"{cls.__name__} takes keyword arguments only, e.g. "
                                 f"{cls.__name__}({names[0]}=...); got a positional {fmt_value(e['input'])}"
                                 if names else f"{cls.__name__} takes no arguments",
                                 owner=cls.__name__)
    if kind in ("missing_keyword_only_argument", "missing_argument", "missing") and len(loc) == 1:
        return UnknownFieldError(f"{cls.__name__}.{loc[0]} is missing; it must be {_allowed(cls, str(loc[0]))}",
                                 path=(str(loc[0]),), detail="is missing", owner=cls.__name__)
    if not loc:  # a model-level error that is not ours (should not happen): keep its text
        return ParameterError(f"{cls.__name__}: {e['msg']}{more}", owner=cls.__name__)
    field = str(loc[0])
    value = e.get("input")
    if len(loc) > 1 and kind in ("missing", "too_short", "too_long"):  # a sequence of the wrong length
        loc = loc[:-1]
        value = kwargs.get(field, value)
        for key in loc[1:]:
            value = value[key] if isinstance(value, (dict, list, tuple)) else value
    if len(loc) == 1:
        allowed = _allowed(cls, field)
    else:  # inside a tuple or a table: what its element accepts
        allowed = _describe(_type_at(_field_type(cls, field), len(loc) - 1))
    where = field + "".join(f"[{i}]" if isinstance(i, int) else f".{i}" for i in loc[1:])
    if kind.endswith("_type") and kind not in ("bool_type",) and not kind.startswith("dataclass") \
            and not kind.startswith("is_instance") and allowed.startswith("in "):
        allowed = "a number " + allowed   # "mass must be a number in (0, inf), got '3.6'"
    if kind in ("dataclass_exact_type", "dataclass_type", "is_instance_of", "model_type"):
        value_text = type(value).__name__
    else:
        value_text = fmt_value(value)
    sep = ";" if kind == "literal_error" else ","   # "must be one of sign, sat; got 'tanh'"
    detail = f"must be {allowed}{sep} got {value_text}{more}"
    return ParameterError(f"{cls.__name__}.{where} {detail}", path=tuple(str(p) for p in loc),
                          detail=detail, owner=cls.__name__)


def _type_at(tp, depth: int):
    """The type `depth` levels inside `tp`: a tuple's element, a dict's value."""
    for _ in range(depth):
        while typing.get_origin(tp) is Annotated:
            tp = typing.get_args(tp)[0]
        args = typing.get_args(tp)
        origin = typing.get_origin(tp)
        if origin is dict and len(args) == 2:
            tp = args[1]
        elif origin is tuple and args:
            tp = args[0]
        else:
            return tp
    return tp


# --------------------------------------------------------------------------- the decorator

def params(cls=None, /):
    """Class decorator: a frozen, keyword-only dataclass validated by pydantic (see module doc).

    The one-line change for a new law or layer: ``@dataclass(frozen=True, kw_only=True)`` ->
    ``@params`` (``from ismc.schema import params``)."""
    if cls is None:
        return params
    pcls = _pydantic_dataclass(cls, frozen=True, kw_only=True, config=CONFIG)
    validate = pcls.__pydantic_validator__.validate_python

    # pydantic's own __init__ does exactly this call; calling the validator directly saves a
    # Python frame per construction (campaigns build ~20 000 configs)
    @functools.wraps(pcls.__init__)
    def __init__(self, *args, **kwargs):
        if any(type(v) is np.bool_ for v in kwargs.values()):
            # np.bool_ is refused as a number like bool (pydantic would take it as 0 / 1)
            kwargs = {k: bool(v) if type(v) is np.bool_ else v for k, v in kwargs.items()}
        try:
            validate(ArgsKwargs(args, kwargs), self_instance=self)
        except ValidationError as exc:
            raise _one_line(pcls, exc, kwargs) from None

    pcls.__init__ = __init__
    pcls.__ismc_params__ = True
    return pcls


def is_params(obj) -> bool:
    return dataclasses.is_dataclass(obj) and getattr(obj, "__ismc_params__", False)


# --------------------------------------------------------------------------- plain data

def _tag_of(tp) -> Tagged | None:
    if typing.get_origin(tp) is Annotated:
        for m in typing.get_args(tp)[1:]:
            if isinstance(m, Tagged):
                return m
    return None


def _dataclass_of(tp) -> type | None:
    """The parameter class a field holds (through Annotated / Optional), or None."""
    if typing.get_origin(tp) is Annotated:
        tp = typing.get_args(tp)[0]
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return tp
    return None


def _prefixed(exc: ParameterError, prefix: tuple[str, ...]) -> ParameterError:
    if not exc.detail or not exc.path:
        if prefix and not exc.path:
            return ParameterError(f"{'.'.join(prefix)}: {exc}", path=prefix, detail=str(exc))
        return exc
    path = prefix + exc.path
    cls = UnknownFieldError if isinstance(exc, UnknownFieldError) else ParameterError
    return cls(f"{_dotted(path)} {exc.detail}", path=path, detail=exc.detail)


def _dotted(path) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if p.isdigit() else (("." if out else "") + p)
    return out


def build(cls: type, data: Mapping, *, path: tuple[str, ...] = (), complete: bool = True):
    """`cls` built from plain data (dicts, lists, numbers, strings; "inf" for infinity), through
    its own validated constructor. Every key must be a field (an unknown one is an error); with
    `complete`, every field must be given (a stored config lists them all: a missing key is an
    error, never a silent default). Nested parameter classes are built from their dicts, a
    `Tagged` field from a dict with its ``name``. Errors name the path from the root."""
    if not isinstance(data, Mapping):
        raise ParameterError(f"{_dotted(path) or cls.__name__} must be a table of the fields of {cls.__name__}, "
                             f"got {type(data).__name__}", path=path,
                             detail=f"must be a table of the fields of {cls.__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    hints = typing.get_type_hints(cls, include_extras=True)
    for key in data:
        if key not in fields:
            here = path + (str(key),)
            raise UnknownFieldError(f"{_dotted(here)}: {cls.__name__} has no field {key!r}; its fields are "
                                    f"{', '.join(fields)}", path=here,
                                    detail=f"is not a field of {cls.__name__} (its fields: {', '.join(fields)})")
    if complete:
        for name in fields:
            if name not in data:
                here = path + (name,)
                raise UnknownFieldError(f"{_dotted(here)} is missing; a complete {cls.__name__} lists every "
                                        f"field: {', '.join(fields)}", path=here, detail="is missing")
    kwargs = {}
    for key, value in data.items():
        tp = hints.get(key)
        here = path + (key,)
        tag = _tag_of(tp)
        sub = _dataclass_of(tp)
        if tag is not None and isinstance(value, Mapping):
            inner = dict(value)
            if "name" not in inner:
                raise UnknownFieldError(f"{_dotted(here)}.name is missing: say which {tag.what} "
                                        f"(name = ...)", path=here + ("name",), detail="is missing")
            try:
                sub = tag.resolve(inner.pop("name"))
            except ParameterError as exc:  # "controller must be one of ..." -> "must be one of ..."
                text = str(exc)
                detail = text.partition(" ")[2] if text.partition(" ")[2].startswith("must") else text
                raise ParameterError(f"{_dotted(here + ('name',))} {detail}", path=here + ("name",),
                                     detail=detail) from None
            kwargs[key] = build(sub, inner, path=here, complete=complete)
        elif sub is not None and isinstance(value, Mapping):
            kwargs[key] = build(sub, value, path=here, complete=complete)
        else:
            kwargs[key] = _restore(value)
    try:
        return cls(**kwargs)
    except ParameterError as exc:
        raise _prefixed(exc, path) from None


def _restore(v):
    # JSON has no infinity: to_data writes it as the string "inf"
    if isinstance(v, str) and v in ("inf", "-inf"):
        return float(v)
    if isinstance(v, list):
        return [_restore(x) for x in v]
    return v


def to_data(obj, *, json: bool = True):
    """Plain data of a parameter object, inverse of `build`: dicts of fields, tuples as lists,
    a `Tagged` field with its ``name`` first; with `json`, infinities as "inf" / "-inf"."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        hints = typing.get_type_hints(type(obj), include_extras=True)
        out = {}
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            tag = _tag_of(hints.get(f.name))
            d = to_data(v, json=json)
            out[f.name] = {"name": tag.name_of(v), **d} if tag is not None else d
        return out
    if isinstance(obj, (list, tuple)):
        return [to_data(x, json=json) for x in obj]
    if json and isinstance(obj, float) and math.isinf(obj):
        return "inf" if obj > 0 else "-inf"
    return obj
