"""JSON message payloads of snake_atomic: JSON Schema files in schemas/, and encode / decode / validate.

Every payload carries a "schema" field "snake_atomic/<name>@<version>"; the schema file is
schemas/<name>.json. Decoding checks size, JSON syntax, the schema name and version, and the schema."""
from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources
from typing import Any

import jsonschema

PREFIX = "snake_atomic/"
MAX_PAYLOAD_BYTES = 4 * 1024 * 1024   # a snapshot is ~130 kB; anything near this is an error or an attack


class PayloadError(ValueError):
    """A JSON payload is too large, malformed, of an unknown schema or version, or fails its schema."""


@lru_cache(maxsize=None)
def schema(name: str) -> dict[str, Any]:
    """The JSON Schema of a payload kind, e.g. schema('snapshot')."""
    try:
        text = resources.files(__package__).joinpath("schemas", f"{name}.json").read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PayloadError(f"unknown payload schema {name!r}") from None
    return json.loads(text)


def schema_id(name: str) -> str:
    """'snapshot' -> 'snake_atomic/snapshot@1' (the version the schema file declares)."""
    return f"{PREFIX}{name}@{schema(name)['properties']['schema']['const'].split('@')[1]}"


@lru_cache(maxsize=None)
def _validator(name: str) -> jsonschema.protocols.Validator:
    s = schema(name)
    cls = jsonschema.validators.validator_for(s)
    cls.check_schema(s)
    return cls(s)


def validate(payload: Any, name: str) -> None:
    """Raise PayloadError unless `payload` is a valid `name` payload of the current version."""
    if not isinstance(payload, dict):
        raise PayloadError(f"{name} payload must be a JSON object, got {type(payload).__name__}")
    expected = schema_id(name)
    found = payload.get("schema")
    if found != expected:
        raise PayloadError(f"{name} payload has schema {found!r}, expected {expected!r}")
    error = jsonschema.exceptions.best_match(_validator(name).iter_errors(payload))
    if error is not None:
        where = "/".join(str(p) for p in error.absolute_path) or "(top level)"
        raise PayloadError(f"{name} payload invalid at {where}: {error.message}")


def encode(payload: dict[str, Any], name: str) -> str:
    """Validate and serialise (no NaN, no infinity: they are not JSON)."""
    validate(payload, name)
    try:
        return json.dumps(payload, allow_nan=False, separators=(",", ":"))
    except ValueError as exc:
        raise PayloadError(f"{name} payload not serialisable: {exc}") from exc


def decode(text: str | bytes, name: str) -> dict[str, Any]:
    """Parse and validate a received payload; every failure is a PayloadError with the reason."""
    size = len(text)
    if size > MAX_PAYLOAD_BYTES:
        raise PayloadError(f"{name} payload of {size} bytes exceeds the {MAX_PAYLOAD_BYTES}-byte limit")

    def no_constants(token: str) -> float:
        raise PayloadError(f"{name} payload contains {token}, which is not JSON")

    try:
        payload = json.loads(text, parse_constant=no_constants)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise PayloadError(f"{name} payload is not valid JSON: {exc}") from None
    validate(payload, name)
    return payload
