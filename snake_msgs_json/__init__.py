"""JSON message payloads of snake_atomic: JSON Schema files in schemas/, and encode / decode / validate;
and the one place where untrusted JSON and YAML text (messages, service answers, files) is parsed with
bounds on its size and nesting (loads_bounded, read_json_file, loads_yaml_bounded, read_yaml_file).

Every payload carries a "schema" field "snake_atomic/<name>@<version>"; the schema file is
schemas/<name>.json. Decoding checks size, nesting, JSON syntax, the schema name and version, and the schema."""
from __future__ import annotations

import json
import os
import re
from functools import lru_cache
from importlib import resources
from typing import Any

import jsonschema
import yaml

PREFIX = "snake_atomic/"
MAX_PAYLOAD_BYTES = 4 * 1024 * 1024   # a snapshot is ~130 kB; anything near this is an error or an attack
MAX_DEPTH = 32                        # nesting of arrays / objects; our payloads need < 10 (json recurses: "[" * 100000 crashes it)
MAX_FILE_BYTES = 64 * 1024 * 1024   # a file read whole: a plan / summary is kB, a bag's metadata.yaml tens of kB
_STRINGS = re.compile(r'"(?:[^"\\]|\\.)*"')
_YAML_QUOTED = re.compile(r'"(?:[^"\\]|\\.)*"|\'(?:[^\']|\'\')*\'')
_YAML_COMMENT = re.compile(r"(?:^|\s)#[^\n]*")
_YAML_DASHES = re.compile(r"(?:- +)*")
_YAML_BLOCK_SCALAR = re.compile(r"(?:^|[:\s-])[|>][-+0-9]*\s*(?:#.*)?$")
_BRACKETS = re.compile(r"[^\[\]{}]+")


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
    return make_validator(schema(name))


def make_validator(document: dict[str, Any]) -> jsonschema.protocols.Validator:
    """A validator of the JSON Schema `document` (of the draft its $schema names), the document itself
    checked first (jsonschema.SchemaError for a broken schema). Payload and config schemas both use it."""
    cls = jsonschema.validators.validator_for(document)
    cls.check_schema(document)
    return cls(document)


def schema_error(validator: jsonschema.protocols.Validator, instance: Any) -> tuple[str, str] | None:
    """The most relevant error of `instance` (jsonschema's best_match) as (key path, message), e.g.
    ("bodies.count", "1 is less than the minimum of 2") or ("actions[3].id", ...); the path is "" at the
    top level. None when the instance is valid. The one formatting of schema errors (payloads, config)."""
    error = jsonschema.exceptions.best_match(validator.iter_errors(instance))
    if error is None:
        return None
    path = ""
    for part in error.absolute_path:
        path += f"[{part}]" if isinstance(part, int) else f".{part}" if path else str(part)
    return path, error.message


def validate(payload: Any, name: str) -> None:
    """Raise PayloadError unless `payload` is a valid `name` payload of the current version."""
    if not isinstance(payload, dict):
        raise PayloadError(f"{name} payload must be a JSON object, got {type(payload).__name__}")
    expected = schema_id(name)
    found = payload.get("schema")
    if found != expected:
        raise PayloadError(f"{name} payload has schema {found!r}, expected {expected!r}")
    error = schema_error(_validator(name), payload)
    if error is not None:
        raise PayloadError(f"{name} payload invalid at {error[0] or '(top level)'}: {error[1]}")


def encode(payload: dict[str, Any], name: str, validate_first: bool = True) -> str:
    """Validate and serialise (no NaN, no infinity: they are not JSON).

    validate_first=False is for a hot path whose payloads are built in one place that the tests validate
    kind by kind (the executor's status events: validating each again costs ~0.1 ms, most of an id's cost)."""
    if validate_first:
        validate(payload, name)
    try:
        return json.dumps(payload, allow_nan=False, separators=(",", ":"))
    except ValueError as exc:
        raise PayloadError(f"{name} payload not serialisable: {exc}") from exc


def decode(text: str | bytes, name: str) -> dict[str, Any]:
    """Parse (bounded: size, depth; loads_bounded) and validate a received payload; every failure is a
    PayloadError with the reason."""
    payload = loads_bounded(text, f"{name} payload")
    validate(payload, name)
    return payload


def nesting_depth(text: str) -> int:
    """The deepest nesting of [ and { outside strings (an upper bound for malformed text), without recursion."""
    brackets = _BRACKETS.sub("", _STRINGS.sub("", text))
    depth = deepest = 0
    for c in brackets:   # only the brackets are left: at most a few per value
        if c in "[{":
            depth += 1
            if depth > deepest:
                deepest = depth
                if deepest > MAX_DEPTH:
                    return deepest
        else:
            depth -= 1
    return deepest


def loads_bounded(text: str | bytes, what: str = "JSON", max_bytes: int = MAX_PAYLOAD_BYTES) -> Any:
    """json.loads for untrusted text (messages, service answers, files) without a schema: size and depth
    bounded (json recurses: "[" * 100000 would raise RecursionError), NaN / Infinity refused (they are not
    JSON); every failure a PayloadError naming `what`."""
    text = _bounded_text(text, what, max_bytes, nesting_depth, "arrays / objects")

    def no_constants(token: str) -> float:
        raise PayloadError(f"{what} contains {token}, which is not JSON")

    try:
        return json.loads(text, parse_constant=no_constants)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise PayloadError(f"{what} is not valid JSON: {exc}") from None
    except RecursionError:   # not reachable after the depth check; kept so that no input can crash a node
        raise PayloadError(f"{what} nests too deep") from None


def loads_yaml_bounded(text: str | bytes, what: str = "YAML", max_bytes: int = MAX_FILE_BYTES) -> Any:
    """yaml.safe_load for untrusted text, with the size and nesting bounds of loads_bounded (yaml's composer
    recurses too); yaml.YAMLError as yaml raises it (the callers say where the syntax is wrong)."""
    text = _bounded_text(text, what, max_bytes, yaml_nesting_depth, "mappings / sequences")
    try:
        return yaml.safe_load(text)
    except RecursionError:   # not reachable after the depth check; kept so that no input can crash a node
        raise PayloadError(f"{what} nests too deep") from None


def read_json_file(path: str | os.PathLike, what: str | None = None, max_bytes: int = MAX_FILE_BYTES) -> Any:
    """A JSON file that someone else may have written (plan.json, summary.json, ...): its size checked
    before it is read, then loads_bounded. PayloadError names the file."""
    what = what or str(path)
    return loads_bounded(_read_bounded(path, what, max_bytes), what, max_bytes)


def read_yaml_file(path: str | os.PathLike, what: str | None = None, max_bytes: int = MAX_FILE_BYTES) -> Any:
    """A YAML file from outside (a --params file, a bag's metadata.yaml, a config folder): its size checked
    before it is read, then loads_yaml_bounded. PayloadError names the file."""
    what = what or str(path)
    return loads_yaml_bounded(_read_bounded(path, what, max_bytes), what, max_bytes)


def _bounded_text(text: str | bytes, what: str, max_bytes: int, depth_of, nested: str) -> str:
    """`text` as str once its size and its nesting (depth_of) are within the limits; else PayloadError."""
    if len(text) > max_bytes:
        raise PayloadError(f"{what} of {len(text)} bytes exceeds the {max_bytes}-byte limit")
    if isinstance(text, (bytes, bytearray)):
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise PayloadError(f"{what} is not valid UTF-8 text: {exc}") from None
    if depth_of(text) > MAX_DEPTH:
        raise PayloadError(f"{what} nests more than {MAX_DEPTH} levels deep ({nested})")
    return text


def _read_bounded(path: str | os.PathLike, what: str, max_bytes: int) -> bytes:
    """A file's bytes, its size checked before it is read (a sparse 1 TB file is refused at once)."""
    try:
        size = os.stat(path).st_size
    except FileNotFoundError:
        raise PayloadError(f"{what}: no such file") from None
    except OSError as exc:
        raise PayloadError(f"{what}: {exc.strerror}") from None
    if size > max_bytes:
        raise PayloadError(f"{what} of {size} bytes exceeds the {max_bytes}-byte limit")
    with open(path, "rb") as handle:
        return handle.read(max_bytes + 1)


def yaml_nesting_depth(text: str) -> int:
    """An upper bound of a YAML text's nesting, without parsing it: the deepest block level (nested
    indentations, each "- " of a compact sequence one more; block scalars' text skipped) plus the deepest
    flow nesting ([ and { outside quoted scalars and comments)."""
    flow = nesting_depth(_YAML_QUOTED.sub("", _YAML_COMMENT.sub("", text)))
    if flow > MAX_DEPTH:
        return flow
    indents: list[int] = []
    block = 0
    scalar_indent: int | None = None   # inside a block scalar (| or >) started at this indentation
    for line in text.splitlines():
        stripped = line.lstrip(" ")
        if not stripped or stripped.startswith("#"):
            continue
        indent = len(line) - len(stripped)
        if scalar_indent is not None:
            if indent > scalar_indent:
                continue
            scalar_indent = None
        while indents and indents[-1] >= indent:
            indents.pop()
        indents.append(indent)
        block = max(block, len(indents) + len(_YAML_DASHES.match(stripped).group(0).split("-")) - 1)
        if _YAML_BLOCK_SCALAR.search(stripped):
            scalar_indent = indent
        if block + flow > MAX_DEPTH:
            break
    return block + flow


def check_param_files(argv: list[str] | None) -> None:
    """PayloadError when a `--params-file FILE` of a ROS argv is too large or nests too deep (rclpy and our
    nodes parse it with recursive parsers); a missing file or bad YAML is left to the node's own message."""
    argv = list(argv or [])
    for flag, path in zip(argv, argv[1:]):
        if flag == "--params-file":
            try:
                read_yaml_file(path, f"parameter file {path}")
            except PayloadError as exc:
                if "no such file" not in str(exc):
                    raise
            except Exception:   # noqa: BLE001 - yaml syntax, encoding: the node reports them in its own words
                pass
