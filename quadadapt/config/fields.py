"""The building blocks of the schema: field types with today's messages, records that validate
on construction, tagged unions, and the translation of pydantic's errors into one line.

Why custom validators in front of pydantic's own: the messages users know ("expected a number,
got str 'fast'", "must be > 0, got -0.5"), strictness (YAML ``true`` is not 1, ``"3"`` is not 3)
and bounded output (a value is never echoed at full length). pydantic still does the structure,
the constraints (``Field(gt=...)``), the tagged unions and the JSON Schema.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import inspect
import math
import numbers
import reprlib
import typing
from typing import Annotated, Any, Callable, Literal, Union

from pydantic import AfterValidator, BeforeValidator, ConfigDict, Field, ValidationError, WithJsonSchema
from pydantic.dataclasses import dataclass as _pydantic_dataclass
from pydantic_core import ArgsKwargs, PydanticCustomError

from quadadapt.errors import ScenarioError

MAX_REPR = 80  # characters of any value echoed in a message
MAX_KEY = 40  # characters of any key echoed in a path
MAX_MESSAGE = 400  # the whole "path: message" part, a last guard

_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict = 2, 4, 4, 4
_REPR.maxstring, _REPR.maxother, _REPR.maxlong = MAX_REPR, MAX_REPR, 40


def short(value: Any) -> str:
    """``repr(value)``, bounded: reprlib never builds the full repr of a large or aliased value."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 128:
        return f"<an integer of {value.bit_length()} bits>"  # repr() itself refuses > 4300 digits
    try:
        text = _REPR.repr(value)
    except Exception:  # a value whose repr fails must not turn an input error into a crash
        text = f"<{type(value).__name__}>"
    return text if len(text) <= MAX_REPR else text[: MAX_REPR - 3] + "..."


def _typename(value: Any) -> str:
    return "null" if value is None else type(value).__name__


def fail(message: str, subpath: str = "") -> PydanticCustomError:
    """An error for pydantic to collect; ``subpath`` (``"key"``, ``"[1].name"``) is appended to the
    location of the validator that raised it, so messages name the exact key."""
    return PydanticCustomError("quadadapt", "{msg}", {"msg": message, "subpath": subpath})


def fmt_bound(bound: Any) -> str:
    if isinstance(bound, float) and bound.is_integer() and abs(bound) < 1e16:
        return repr(int(bound))
    return repr(bound)


# ---------------------------------------------------------------------------- scalar validators
def _number(value: Any) -> float:
    if value is None:
        raise fail("may not be empty")
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or type(value).__name__ == "bool_":
        hint = ""
        if isinstance(value, str):
            try:
                float(value)
                hint = " (YAML 1.1 reads 1e-4 or 1.0e5 as text; write 1.0e-4 or 1.0e+5)"
            except ValueError:
                pass
        raise fail(f"expected a number, got {_typename(value)} {short(value)}{hint}")
    try:
        result = float(value)
    except OverflowError:
        result = math.inf
    if not math.isfinite(result):
        raise fail(f"must be finite, got {short(value)}")
    return result


def _integer(value: Any) -> int:
    if value is None:
        raise fail("may not be empty")
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise fail(f"expected an integer, got {_typename(value)} {short(value)}")
    return int(value)


def _boolean(value: Any) -> bool:
    if value is None:
        raise fail("may not be empty")
    if not isinstance(value, bool) and type(value).__name__ != "bool_":
        raise fail(f"expected true or false, got {_typename(value)} {short(value)}")
    return bool(value)


def _string(max_length: int) -> Callable[[Any], str]:
    def check(value: Any) -> str:
        if value is None:
            raise fail("may not be empty")
        if not isinstance(value, str):
            raise fail(f"expected a string, got {_typename(value)} {short(value)}")
        if len(value) > max_length:
            raise fail(f"at most {max_length} characters, got {len(value)}")
        return value

    return check


def _choice(choices: tuple[str, ...]) -> Callable[[Any], str]:
    def check(value: Any) -> str:
        if value is None:
            raise fail("may not be empty")
        if not isinstance(value, str):
            raise fail(f"expected a string, got {_typename(value)} {short(value)}")
        if value not in choices:
            hint = difflib.get_close_matches(value[:MAX_KEY], choices, n=1)
            extra = f" (did you mean {hint[0]!r}?)" if hint else ""
            raise fail(f"must be one of {list(choices)}, got {short(value)}{extra}")
        return value

    return check


MAX_NAME_BYTES = 128


def _safe_name(value: Any) -> str:
    """A name is used as a folder name (``runs/<name>``): one path component, bounded."""
    value = _string(MAX_NAME_BYTES)(value)
    if not value:
        raise fail("may not be empty")
    if len(value.encode("utf-8")) > MAX_NAME_BYTES:
        raise fail(f"at most {MAX_NAME_BYTES} bytes as UTF-8 (it names a folder)")
    bad = next((c for c in value if c in '/\\:*?"<>|' or not c.isprintable()), None)
    if bad is not None:
        raise fail(f"must be usable as a folder name; {bad!r} is not allowed, got {short(value)}")
    if value.startswith((".", " ", "-")) or value.endswith(" ") or ".." in value:
        raise fail(f"must be usable as a folder name (no leading '.', '-' or space, no '..'), got {short(value)}")
    return value


def _json(schema: dict) -> WithJsonSchema:
    return WithJsonSchema(schema)


# Bounds as pydantic constraints (Field(gt=...)) after our type check, so that they appear in the
# JSON Schema as exclusiveMinimum/maximum and pydantic reports them; we translate the reports.
def _at_least(minimum: float, why: str) -> Callable[[float], float]:
    def check(value: float) -> float:
        if value < minimum:
            raise fail(f"must be >= {fmt_bound(minimum)} ({why}), got {short(value)}")
        return value

    return check


def Num(*, gt: float | None = None, ge: float | None = None, lt: float | None = None, le: float | None = None,
        at_least: tuple[float, str] | None = None) -> Any:
    """A finite number (an integer in the file is read as a float), with bounds. ``at_least``:
    a physical minimum above ``gt=0``, so that "must be > 0" stays the message for a sign error
    and the physical limit gets its reason."""
    base = Annotated[float, Field(gt=gt, ge=ge, lt=lt, le=le), BeforeValidator(_number)]
    if at_least is None:
        return base
    return Annotated[base, AfterValidator(_at_least(*at_least)), WithJsonSchema(
        {"type": "number", "minimum": at_least[0], **({"maximum": le} if le is not None else {})})]


def Int(*, ge: int | None = None, le: int | None = None) -> Any:
    return Annotated[int, Field(ge=ge, le=le), BeforeValidator(_integer)]


Bool = Annotated[bool, BeforeValidator(_boolean)]


def Str(max_length: int = 10_000) -> Any:
    return Annotated[str, Field(max_length=max_length), BeforeValidator(_string(max_length))]


SafeName = Annotated[
    str,
    BeforeValidator(_safe_name),
    _json({"type": "string", "minLength": 1, "maxLength": MAX_NAME_BYTES, "pattern": r"^(?![.\- ])(?!.*\.\.)[^/\\:*?\"<>|]+$"}),
]


def Choice(*choices: str) -> Any:
    return Annotated[Literal[choices], BeforeValidator(_choice(tuple(choices)))]


def _vec3_input(value: Any) -> Any:
    if value is None:
        raise fail("may not be empty")
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return (value, value, value)
    if isinstance(value, (list, tuple)) and len(value) == 3:
        return tuple(value)
    if hasattr(value, "shape") and getattr(value, "shape", None) == (3,):  # a numpy vector from Python
        return tuple(value.tolist())
    raise fail(f"expected a number or a list of 3 numbers, got {short(value)}")


def Vec3(*, gt: float | None = None, ge: float | None = None, lt: float | None = None, le: float | None = None,
         at_least: tuple[float, str] | None = None) -> Any:
    """Three finite numbers; one number in the file means the same on all three axes."""
    item = Num(gt=gt, ge=ge, lt=lt, le=le, at_least=at_least)
    return Annotated[tuple[item, item, item], BeforeValidator(_vec3_input, json_schema_input_type=Union[item, tuple[item, item, item]])]


# ---------------------------------------------------------------------------- declared defaults
def declared(stage: Any, name: str, *, vec3: bool = False) -> Any:
    """The default that ``stage`` declares for its parameter ``name``: a dataclass's field, or a
    keyword of a class's constructor (followed up the MRO through ``**kwargs``) or of a function.
    The schema takes a stage's defaults from here, so each default is declared once, by its stage
    (tests/test_defaults.py checks every pairing). ``vec3``: one number becomes three (a stage's
    "same on every axis"), as the schema writes a Vec3. A missing declaration fails at import,
    naming it: a renamed stage parameter must not leave the schema with a silent default."""
    value = _declared(stage, name)
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, int)):
        value = float(value)  # a numpy scalar: the schema (and its JSON) holds plain floats
    if vec3 and value is not None:
        if isinstance(value, numbers.Real):
            return (float(value),) * 3
        return tuple(float(x) for x in value)
    return value


def _declared(stage: Any, name: str) -> Any:
    label = getattr(stage, "__qualname__", repr(stage))
    if dataclasses.is_dataclass(stage):
        field = next((f for f in dataclasses.fields(stage) if f.name == name), None)
        if field is None:
            raise LookupError(f"{label} takes no parameter {name!r}")
        if field.default is not dataclasses.MISSING:
            return field.default
        if field.default_factory is not dataclasses.MISSING:
            return field.default_factory()
        raise LookupError(f"{label} declares no default for {name!r}")
    functions = [k.__init__ for k in stage.__mro__ if "__init__" in vars(k)] if isinstance(stage, type) else [stage]
    for function in functions:
        parameters = inspect.signature(function).parameters
        if name in parameters:
            default = parameters[name].default
            if default is inspect.Parameter.empty:
                raise LookupError(f"{label} declares no default for {name!r}")
            return default
        if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values()):
            break  # the keyword goes nowhere further up
    raise LookupError(f"{label} takes no parameter {name!r}")


# ---------------------------------------------------------------------------- records
CONFIG = ConfigDict(extra="forbid", revalidate_instances="never")


def _field_names(cls: type) -> list[str]:
    return list(cls.__pydantic_fields__)


def _key_text(key: Any) -> str:
    """A key as it may appear in a path: plain if it is a plain word, else a bounded repr."""
    if isinstance(key, str) and key and key.isprintable() and " " not in key and len(key) <= MAX_KEY:
        return key
    return short(key)


def unknown_key_message(key: Any, known: list[str]) -> str:
    hint = difflib.get_close_matches(str(key)[:MAX_KEY], known, n=1, cutoff=0.6)
    return "unknown key" + (f"; did you mean {hint[0]!r}?" if hint else f"; known keys: {', '.join(known)}")


def check_mapping_keys(cls: type, data: Any) -> Any:
    """Unknown keys first, with a suggestion, then the USED_BY rule: keys that the chosen variant
    (rotor mode, trajectory type, yaw type) would ignore are errors, not silently unused. In a
    file it is the key's presence that counts; built in Python every field has a value, so there
    the rule is checked on values (:func:`check_used_by_values`)."""
    known = _field_names(cls)
    if isinstance(data, ArgsKwargs):
        for key in data.kwargs or {}:
            if key not in known:
                raise fail(unknown_key_message(key, known), _key_text(key))
        return data
    if not isinstance(data, dict):
        return data
    for key in data:
        if key not in known:
            raise fail(unknown_key_message(key, known), _key_text(key))
    used_by = getattr(cls, "USED_BY", None)
    if used_by is not None:
        selector, table = used_by
        chosen = data.get(selector, cls.__pydantic_fields__[selector].default)
        if isinstance(chosen, str) and chosen in table:
            for key in data:
                if key != selector and key not in table[chosen]:
                    uses = ", ".join(table[chosen]) or "no other keys"
                    raise fail(f"not used by {selector} {chosen!r} (it uses {uses})", key)
    return data


@functools.lru_cache(maxsize=None)
def _default_of(cls: type, name: str) -> Any:
    """A field's default; cached (records are frozen, so the factory's product can be shared)."""
    info = cls.__pydantic_fields__[name]
    if info.default_factory is not None:
        return info.default_factory()
    return info.default


def check_used_by_values(obj: Any) -> Any:
    """The USED_BY rule on a built record: an ignored field must keep its default."""
    used_by = getattr(type(obj), "USED_BY", None)
    if used_by is None:
        return obj
    selector, table = used_by
    chosen = getattr(obj, selector)
    for name in _field_names(type(obj)):
        if name != selector and name not in table.get(chosen, ()) and getattr(obj, name) != _default_of(type(obj), name):
            uses = ", ".join(table[chosen]) or "no other keys"
            raise fail(f"not used by {selector} {chosen!r} (it uses {uses})", name)
    return obj




def record(cls: type) -> type:
    """A frozen pydantic dataclass whose construction from Python raises :class:`ScenarioError`
    with the same one-line message as a file would get. ``dataclasses.replace`` goes through
    ``__init__``, so a changed copy is validated again (there is no unvalidated copy path)."""
    cls = _pydantic_dataclass(cls, frozen=True, config=CONFIG)
    init = cls.__init__

    @functools.wraps(init)
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        if args:  # positional arguments by field name, so that messages name the field
            names = list(cls.__pydantic_fields__)
            if len(args) > len(names):
                raise ScenarioError(f"{cls.__name__}: takes at most {len(names)} positional arguments, got {len(args)}")
            kwargs = {**dict(zip(names, args)), **kwargs}
        try:
            init(self, **kwargs)
        except ValidationError as exc:
            raise ScenarioError(f"{cls.__name__}: {render(exc, cls)}") from None

    cls.__init__ = __init__
    return cls


def _mapping(value: Any) -> Any:
    if value is None:
        return {}
    if isinstance(value, dict) or dataclasses.is_dataclass(value):
        return value
    raise fail(f"expected a mapping of keys to values, got {_typename(value)} {short(value)}")


def Section(cls: type, *, optional: bool = False) -> Any:
    """A nested section; ``key:`` with nothing after it means the defaults (as today)."""
    if optional:  # None stays None (say, no bound on a metric)
        return Annotated[cls, BeforeValidator(lambda v: v if v is None else _mapping(v), json_schema_input_type=typing.Optional[cls])]
    return Annotated[cls, BeforeValidator(_mapping, json_schema_input_type=typing.Optional[cls])]


# ---------------------------------------------------------------------------- tagged unions
def _tag_of(member: type) -> str:
    return typing.get_args(member.__pydantic_fields__["type"].annotation)[0]


# Records whose ``type:`` the JSON Schema must require: the members other than a union's
# default. Every member's ``type`` has a default, so without this a mapping with no ``type``
# (the default member, as the parser reads it) would match several members of the schema's oneOf.
_TYPE_REQUIRED: set[str] = set()


def require_tags(schema: dict[str, Any]) -> dict[str, Any]:
    """``schema`` (a generated JSON Schema, changed in place and returned) with ``type`` required
    in the non-default members of tagged unions that have a default (see :func:`TaggedUnion`)."""
    for name, definition in schema.get("$defs", {}).items():
        if name in _TYPE_REQUIRED and "type" not in definition.get("required", []):
            definition["required"] = ["type", *definition.get("required", [])]
    return schema


def TaggedUnion(members: tuple[type, ...], *, default: str | None = None) -> Any:
    """A choice of record by its ``type:`` key (pydantic's discriminated union). Adding a member is
    one record class with ``type: Literal["name"]`` and its name in the ``members`` tuple."""
    tags = [_tag_of(m) for m in members]
    if default is not None:
        _TYPE_REQUIRED.update(m.__name__ for m, tag in zip(members, tags) if tag != default)

    def before(value: Any) -> Any:
        if value is None and default is not None:
            return {"type": default}
        if isinstance(value, dict):
            if "type" not in value:
                if default is not None:
                    return {"type": default, **value}
                raise fail(f"missing: say which, one of {tags}", "type")
            tag = value["type"]
            if not isinstance(tag, str) or tag not in tags:
                hint = difflib.get_close_matches(str(tag)[:MAX_KEY], tags, n=1)
                extra = f" (did you mean {hint[0]!r}?)" if hint else ""
                raise fail(f"must be one of {tags}, got {short(tag)}{extra}", "type")
            return value
        if dataclasses.is_dataclass(value) and type(value) in members:
            return value
        raise fail(f"expected a mapping with a type: ({', '.join(tags)}), got {_typename(value)} {short(value)}")

    union = Annotated[Union[members] if len(members) > 1 else members[0], Field(discriminator="type")]
    # The schema an editor sees: the discriminated union (and null where a default member exists).
    shown = typing.Optional[union] if default is not None else union
    return Annotated[union, BeforeValidator(before, json_schema_input_type=shown)]


# ---------------------------------------------------------------------------- error translation
def _unwrap(tp: Any) -> Any:
    while True:
        origin = typing.get_origin(tp)
        if origin is Annotated:
            tp = typing.get_args(tp)[0]
        elif origin is Union and type(None) in typing.get_args(tp) and len(typing.get_args(tp)) == 2:
            tp = next(a for a in typing.get_args(tp) if a is not type(None))
        else:
            return tp


def _walk(root: Any, loc: tuple) -> tuple[list[str], Any]:
    """Render pydantic's location as ``a.b[1].c`` (dropping a tagged union's tag, which is not a
    key in the file) and return the type at the parent of the last step."""
    parts: list[str] = []
    tp: Any = root
    parent: Any = None
    for item in loc:
        if item == "[key]":  # pydantic's marker for "the key itself was wrong"; the message says so
            continue
        tp = _unwrap(tp)
        origin = typing.get_origin(tp)
        if origin is Union:  # a tagged union: pydantic puts the tag into the location
            member = next((m for m in typing.get_args(tp) if dataclasses.is_dataclass(m) and _tag_of(m) == item), None)
            if member is not None:
                tp = member
                continue
        if (dataclasses.is_dataclass(tp) and isinstance(item, str) and item not in tp.__pydantic_fields__
                and "type" in tp.__pydantic_fields__ and _tag_of(tp) == item):
            continue  # a one-member tagged union: the same tag in the location
        parent = tp
        if isinstance(item, int):
            parts.append(f"[{item}]")
            args = typing.get_args(tp)
            if origin in (list, tuple) and args:
                tp = args[0] if (origin is list or (len(args) == 2 and args[1] is Ellipsis)) else args[min(item, len(args) - 1)]
            else:
                tp = None
            continue
        parts.append(("." if parts else "") + _key_text(item))
        if dataclasses.is_dataclass(tp) and isinstance(item, str) and item in getattr(tp, "__pydantic_fields__", {}):
            tp = tp.__pydantic_fields__[item].annotation
        elif origin is dict:
            tp = typing.get_args(tp)[1] if typing.get_args(tp) else None
        else:
            tp = None
    return parts, parent


_WORDS = {"greater_than": ("gt", ">"), "greater_than_equal": ("ge", ">="), "less_than": ("lt", "<"), "less_than_equal": ("le", "<=")}


def render(exc: ValidationError, root: Any) -> str:
    """The first of pydantic's errors as ``dotted.path: what was wrong`` (one line, bounded)."""
    errors = exc.errors(include_url=False)
    if not errors:
        return "invalid"
    err = errors[0]
    kind, ctx = err["type"], err.get("ctx") or {}
    parts, parent = _walk(root, tuple(err["loc"]))
    if kind == "quadadapt":
        message = str(ctx["msg"])
        sub = str(ctx.get("subpath") or "")
        if sub:
            parts.append(sub if sub.startswith("[") or not parts else "." + sub)
    elif kind in _WORDS:
        key, word = _WORDS[kind]
        message = f"must be {word} {fmt_bound(ctx[key])}, got {short(err['input'])}"
    elif kind in ("extra_forbidden", "unexpected_keyword_argument"):
        known = list(getattr(parent, "__pydantic_fields__", {})) if dataclasses.is_dataclass(parent) else []
        message = unknown_key_message(err["loc"][-1] if err["loc"] else "", known) if known else "unknown key"
    elif kind in ("missing", "missing_argument"):
        message = "missing"
    elif kind in ("too_long", "too_short"):
        message = f"expected {ctx.get('max_length', ctx.get('min_length'))} items or fewer" if kind == "too_long" else "too few items"
    else:  # pydantic's own words; they do not echo the input
        message = str(err.get("msg", kind))
        if kind == "value_error":  # a validator's ValueError: its own words, without pydantic's label
            message = message.removeprefix("Value error, ")
    path = "".join(parts)
    text = f"{path}: {message}" if path else message
    text = " ".join(text.split("\n"))
    return text if len(text) <= MAX_MESSAGE else text[: MAX_MESSAGE - 3] + "..."
