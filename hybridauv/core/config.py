"""Loading TOML data files into validated, frozen pydantic models.

Every model derives from :class:`FrozenModel` (frozen, unknown keys forbidden). Errors
are re-raised as :class:`~hybridauv.core.errors.ConfigError` naming the file, the key
path, the bad value and the rule.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError

from .errors import ConfigError

ModelT = TypeVar("ModelT", bound=BaseModel)


class FrozenModel(BaseModel):
    """Base of every configuration model: immutable, no unknown keys."""

    # allow_inf_nan=False: a NaN or an infinity in a data file is named at its key, not
    # discovered later as a misleading failure elsewhere (a field that means "no bound"
    # by infinity opts back in with ``Field(allow_inf_nan=True)``).
    model_config = ConfigDict(frozen=True, extra="forbid", arbitrary_types_allowed=False, allow_inf_nan=False)


def format_validation_error(source: str, err: ValidationError) -> str:
    """One line per problem: ``file: key.path = value: rule``."""
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "<top level>"
        kind = e["type"]
        if kind == "extra_forbidden":
            rule = "unknown key (check the spelling; allowed keys are listed in the docs)"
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
        raise ConfigError(format_validation_error(source, err)) from None


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; a syntax error names the file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such file")
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not a text (UTF-8 TOML) file: byte {err.start} cannot be decoded") from None
    except OSError as err:
        raise ConfigError(f"{path}: cannot be read ({err.strerror or err})") from None


def load_model(model: type[ModelT], path: str | Path) -> ModelT:
    """Read and validate one TOML file."""
    return validate_mapping(model, read_toml(path), str(path))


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
