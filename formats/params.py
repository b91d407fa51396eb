"""The one config system: typed, frozen params sections read from params.yaml or a profile.

Every section is a :class:`Params` model (pydantic, frozen, unknown keys rejected, ranges in the
fields). :func:`load_section` reads one section; :func:`section_errors` lists every problem of one
section at once, each naming the file, the dotted key, the value given and what is allowed.

A profile is a params file that may start with ``extends: <path>`` (relative to the profile): the
base file is read first and the profile's keys override it, section by section and key by key
(lists and scalars replace, mappings merge). Without ``extends`` a profile stands alone, and the
sections it omits take their defaults.
"""

from __future__ import annotations

import difflib
import re
from pathlib import Path
from typing import Any, TypeVar, get_args

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

EXTENDS = "extends"
P = TypeVar("P", bound="Params")


class Params(BaseModel):
    """Base of every params section: frozen, unknown keys are errors, values checked against their type."""

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)

    def replace(self: P, **changes: Any) -> P:
        """A copy with `changes`, validated as a new section is (pydantic's model_copy is not)."""
        return self.model_validate({**dict(self), **changes})

    def merged(self: P, overrides: dict) -> P:
        """A copy with `overrides` merged in key by key (nested sections too, as `extends:` merges a
        params file over its base), validated."""
        return self.model_validate(merge(self.model_dump(), overrides))


class ParamsError(ValueError):
    """A params file that does not validate; `problems` holds one line per bad key."""

    def __init__(self, path: Path | None, problems: list[str]):
        self.path, self.problems = path, problems
        where = f"{path}: " if path else ""
        super().__init__(where + "; ".join(problems))


def merge(base: dict, override: dict) -> dict:
    """`base` with `override`'s keys, nested dicts merged key by key."""
    merged = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def read_params(path: Path, _seen: tuple[Path, ...] = ()) -> dict:
    """The whole params mapping of `path`, with its ``extends`` chain resolved."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: params file not found; pass --params with the project's params.yaml "
            "or a file under profiles/"
        )
    if path.resolve() in _seen:
        raise ParamsError(path, [f"`{EXTENDS}` chain loops back to {path}"])
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as error:
        raise ParamsError(path, [f"not valid YAML ({error})"]) from error
    if not isinstance(data, dict):
        raise ParamsError(path, ["the file must be a mapping of sections"])
    base = data.pop(EXTENDS, None)
    if base is None:
        return data
    return merge(read_params(path.parent / base, (*_seen, path.resolve())), data)


def _field_at(model: type[BaseModel] | None, loc: tuple):
    """The field at the dotted path `loc` below `model` (through optional sections), or None."""
    field = None
    for part in loc:
        field = model.model_fields.get(part) if model else None
        if field is None:
            return None
        model = _section_model(field.annotation)
    return field


def _describe(model: type[BaseModel], loc: tuple) -> str:
    """The allowed range or meaning of the field at `loc`, from its metadata, where it has one."""
    field = _field_at(model, loc)
    if field is None:
        return ""
    bounds = [
        f"{name} {getattr(m, attr)}"
        for m in field.metadata
        for attr, name in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<="))
        if hasattr(m, attr)
    ]
    return ", ".join(bounds)


def section_errors(model: type[Params], data: object, section: str) -> list[str]:
    """Every problem of one section's mapping, one line each (empty when it validates)."""
    try:
        model.model_validate(data if data is not None else {})
    except ValidationError as error:
        lines = []
        for problem in error.errors():
            loc = tuple(p for p in problem["loc"] if not isinstance(p, int))
            key = ".".join([section, *map(str, problem["loc"])])
            allowed = _describe(model, loc)
            value = problem.get("input")
            given = "(missing)" if problem["type"] == "missing" else repr(value)
            shown = "" if isinstance(value, dict) else f" = {given}"  # a whole section is not repeated
            if problem["type"] == "extra_forbidden":
                known = _known_keys(model, loc[:-1])
                close = difflib.get_close_matches(str(loc[-1]), known, n=1)
                hint = f"did you mean {close[0]!r}? " if close else ""
                lines.append(f"{key}: unknown key; {hint}known keys here: {', '.join(known)}")
            else:
                hint = _closest_choice(problem)
                lines.append(
                    f"{key}{shown}: {problem['msg']}{hint}" + (f" (allowed: {allowed})" if allowed else "")
                )
        return lines
    return []


def _closest_choice(problem: dict) -> str:
    """ "; did you mean 'x'?" for a value that is not one of a Literal's choices but close to one."""
    if problem["type"] != "literal_error":
        return ""
    choices = re.findall(r"'([^']*)'", problem["ctx"]["expected"])
    close = difflib.get_close_matches(str(problem.get("input")), choices, n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def _section_model(annotation: object) -> type[BaseModel] | None:
    """The params model a field holds, also where it is optional (`X | None`)."""
    for candidate in (annotation, *get_args(annotation)):
        if isinstance(candidate, type) and issubclass(candidate, BaseModel):
            return candidate
    return None


def _known_keys(model: type[BaseModel], loc: tuple) -> list[str]:
    if loc:
        field = _field_at(model, loc)
        model = _section_model(field.annotation) if field else None
    return sorted(model.model_fields) if model else []


def load_section(model: type[P], params_file: Path | None, section: str, required: bool = False) -> P:
    """Section `section` of `params_file` as `model` (its defaults when the file is None or the
    section absent, unless `required`); a bad section raises ParamsError naming every bad key."""
    if params_file is None:
        return model()
    data = read_params(Path(params_file))
    if section not in data and required:
        raise ParamsError(Path(params_file), [f"no `{section}:` section; add one (see docs/)"])
    problems = section_errors(model, data.get(section), section)
    if problems:
        raise ParamsError(Path(params_file), problems)
    return model.model_validate(data.get(section) or {})
