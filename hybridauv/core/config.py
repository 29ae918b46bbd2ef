"""Loading TOML data files into validated, frozen pydantic models.

Every model derives from :class:`FrozenModel` (frozen, unknown keys forbidden). Errors
are re-raised as :class:`~hybridauv.core.errors.ConfigError` naming the file, the key
path, the bad value and the rule.
"""

from __future__ import annotations

import json
import tomllib
from importlib import resources
from pathlib import Path
from types import UnionType
from typing import Annotated, Any, Literal, TypeVar, Union, get_args, get_origin

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .errors import ConfigError

__all__ = ["ModelT", "Vec3", "Vec6", "Mat3", "Mat6", "Positive", "NonNegative", "FrozenModel",
           "unknown_key_rule", "format_validation_error", "validate_mapping", "read_toml", "read_toml_bytes",
           "toml_value", "toml_document", "builtin_names", "resolve_data_file"]

ModelT = TypeVar("ModelT", bound=BaseModel)

# Field types of the data files (SI units).
Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]
Mat6 = tuple[Vec6, Vec6, Vec6, Vec6, Vec6, Vec6]
Positive = Annotated[float, Field(gt=0.0)]
NonNegative = Annotated[float, Field(ge=0.0)]


class FrozenModel(BaseModel):
    """Base of every configuration model: immutable, no unknown keys."""

    # allow_inf_nan=False: a NaN or an infinity in a data file is named at its key, not
    # discovered later as a misleading failure elsewhere (a field that means "no bound"
    # by infinity opts back in with ``Field(allow_inf_nan=True)``).
    model_config = ConfigDict(frozen=True, extra="forbid", arbitrary_types_allowed=False, allow_inf_nan=False)


def _field_types(annotation) -> list:
    """The model classes (and containers) an annotation can hold, unions and Optional opened."""
    origin = get_origin(annotation)
    if origin is Annotated:
        return _field_types(get_args(annotation)[0])
    if origin is Union or origin is UnionType:
        return [t for a in get_args(annotation) for t in _field_types(a)]
    return [annotation]


def _keys_at(model, loc: tuple) -> list[str]:
    """The keys allowed in the table at ``loc`` (a pydantic error's location) of ``model``;
    empty when the location cannot be followed through the schema."""
    types = _field_types(model)
    for part in loc:
        nxt = []
        for t in types:
            origin = get_origin(t)
            if isinstance(t, type) and issubclass(t, BaseModel):
                if isinstance(part, str) and part in t.model_fields:
                    nxt += _field_types(t.model_fields[part].annotation)
                elif isinstance(part, str):  # a discriminated union's tag: the member itself
                    tags = [f for f in t.model_fields.values() if get_origin(f.annotation) is Literal
                            and part in get_args(f.annotation)]
                    nxt += [t] if tags else []
            elif origin in (tuple, list) and isinstance(part, int):
                args = [a for a in get_args(t) if a is not Ellipsis]
                nxt += [x for a in args for x in _field_types(a)]
            elif origin is dict and isinstance(part, str):
                nxt += _field_types(get_args(t)[1])
        types = nxt
    return sorted({k for t in types if isinstance(t, type) and issubclass(t, BaseModel) for k in t.model_fields})


def unknown_key_rule(key: str, allowed: list[str]) -> str:
    """The rule of an unknown key: "did you mean" the closest allowed key, else the allowed keys."""
    import difflib

    close = difflib.get_close_matches(str(key), allowed, n=1, cutoff=0.6)
    if close:
        return f"unknown key; did you mean '{close[0]}'?"
    if allowed:
        return f"unknown key; allowed keys here: {', '.join(allowed)}"
    return "unknown key (check the spelling; allowed keys are listed in the docs)"


def format_validation_error(source: str, err: ValidationError, model=None) -> str:
    """One line per problem: ``file: key.path = value: rule``; an unknown key (``model``
    given) gets the closest allowed key ("did you mean")."""
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "<top level>"
        kind = e["type"]
        if kind == "extra_forbidden":
            allowed = _keys_at(model, tuple(e["loc"][:-1])) if model is not None else []
            rule = unknown_key_rule(e["loc"][-1], allowed)
        elif kind == "missing":
            rule = "required key is missing"
        else:
            rule = e["msg"]
        if kind == "value_error" and rule.startswith("Value error, "):
            rule = rule[len("Value error, "):]
        value = e.get("input")
        # a rule over the whole file (or a table) names its keys itself: the table is not repeated
        shown = "" if kind == "missing" or isinstance(value, dict) else f" = {value!r}"
        if len(shown) > 120:
            shown = shown[:117] + "..."
        lines.append(f"{source}: {loc}{shown}: {rule}")
    return "\n".join(lines)


def validate_mapping(model: type[ModelT], data: dict[str, Any], source: str) -> ModelT:
    """Validate ``data`` against ``model``; errors name ``source`` and the key."""
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise ConfigError(format_validation_error(source, err, model)) from None


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; a syntax error names the file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such file")
    try:
        return read_toml_bytes(path, path.read_bytes())
    except OSError as err:
        raise ConfigError(f"{path}: cannot be read ({err.strerror or err})") from None


def read_toml_bytes(path: str | Path, content: bytes) -> dict[str, Any]:
    """Parse ``content``, the bytes of the TOML file ``path``; a syntax error names the file."""
    try:
        return tomllib.loads(content.decode("utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not a text (UTF-8 TOML) file: byte {err.start} cannot be decoded") from None


def toml_value(value: Any, indent: str = "", multiline: bool = True) -> str:
    """TOML text of a value: bool, int, float (shortest round-trip text, inf, nan), str,
    list/tuple (with ``multiline``, arrays of arrays or of strings one element per line
    after ``indent``), dict (inline table on one line, None entries left out)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)  # shortest text that parses back to the same float
        return text + ".0" if text.lstrip("-").isdigit() else text
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, (list, tuple)):
        if multiline and value and isinstance(value[0], (list, tuple, str)):
            rows = [indent + "  " + toml_value(v) + "," for v in value]
            return "[\n" + "\n".join(rows) + "\n" + indent + "]"
        return "[" + ", ".join(toml_value(v, multiline=False) for v in value) + "]"
    if isinstance(value, dict):
        items = (f"{_toml_key(k)} = {toml_value(v, multiline=False)}" for k, v in value.items() if v is not None)
        return "{ " + ", ".join(items) + " }"
    raise TypeError(f"cannot write {value!r} to TOML")


def _toml_key(key: str) -> str:
    return key if key.replace("_", "").replace("-", "").isalnum() else json.dumps(key)


def toml_document(data: dict[str, Any], header: tuple[str, ...] | list[str] = ()) -> str:
    """A TOML document of a nested mapping: scalars and arrays first, then ``[tables]`` and
    ``[[arrays of tables]]`` (a list of dicts); None values left out; ``header`` lines as
    comments at the top. :func:`read_toml` reads it back to the same mapping."""
    lines = [f"# {h}" for h in header]

    def is_table_array(v) -> bool:
        return isinstance(v, (list, tuple)) and bool(v) and isinstance(v[0], dict)

    def body(node: dict, prefix: str) -> None:
        for k, v in node.items():
            if v is not None and not isinstance(v, dict) and not is_table_array(v):
                lines.append(f"{_toml_key(k)} = {toml_value(v)}")
        for k, v in node.items():
            name = f"{prefix}{_toml_key(k)}"
            if isinstance(v, dict):
                lines.extend(["", f"[{name}]"])
                body(v, name + ".")
            elif is_table_array(v):
                for item in v:
                    lines.extend(["", f"[[{name}]]"])
                    body(item, name + ".")

    body(data, "")
    return "\n".join(lines) + "\n"


def builtin_names(package: str) -> list[str]:
    """Names of the TOML files shipped in ``package``'s ``data`` folder (without suffix)."""
    folder = resources.files(package) / "data"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def resolve_data_file(kind: str, package: str, name_or_path: str | Path) -> Path:
    """A built-in name (``oid1``) of ``package``'s data folder, or a path to a TOML file.

    ``kind`` names the thing in the error ("vehicle", "controller", "scenario").
    """
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    candidate = Path(str(resources.files(package) / "data" / f"{name_or_path}.toml"))
    if not candidate.is_file():
        raise ConfigError(f"unknown {kind} '{name_or_path}': not a file and not a built-in "
                          f"(built-ins: {builtin_names(package)})")
    return candidate
