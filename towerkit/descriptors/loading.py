"""Load descriptors from YAML (safe_load only) and turn validation errors into `file:line:col` lines.

Each pydantic error's `loc` is walked through the `yaml.compose` node tree so the message points at the exact key or
value the user must fix.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from towerkit.descriptors.models import Airport, Camera
from towerkit.errors import DescriptorError

M = TypeVar("M", bound=BaseModel)


def _node_at(root: yaml.Node | None, loc: tuple[object, ...]) -> tuple[yaml.Node | None, bool]:
    """The deepest YAML node along `loc`; the flag says whether the whole path was found."""
    node = root
    for part in loc:
        if isinstance(node, yaml.MappingNode):
            match = next(((k, v) for k, v in node.value if isinstance(k, yaml.ScalarNode) and k.value == str(part)), None)
            if match is None:
                return node, False
            node = match[1]
        elif isinstance(node, yaml.SequenceNode) and isinstance(part, int) and 0 <= part < len(node.value):
            node = node.value[part]
        else:
            return node, False
    return node, True


def _key_node(root: yaml.Node | None, loc: tuple[object, ...]) -> yaml.Node | None:
    """For an unknown key, the node of the key itself (its parent mapping holds it)."""
    parent, found = _node_at(root, loc[:-1])
    if found and isinstance(parent, yaml.MappingNode):
        for key, _ in parent.value:
            if isinstance(key, yaml.ScalarNode) and key.value == str(loc[-1]):
                return key
    return None


def _format_problem(path: Path, root: yaml.Node | None, error: dict) -> str:
    loc = tuple(part for part in error["loc"] if not (isinstance(part, str) and part.startswith("function-")))
    node = _key_node(root, loc) if error["type"] == "extra_forbidden" else None
    if node is None:
        node, _ = _node_at(root, loc)
    line, col = (node.start_mark.line + 1, node.start_mark.column + 1) if node is not None else (1, 1)
    field = ".".join(str(p) for p in loc) or "(document)"
    message = error["msg"].removeprefix("Value error, ")
    if error["type"] == "extra_forbidden":
        message = "unknown key (misspelled?)"
    got = error.get("input")
    got_text = "" if isinstance(got, (dict, list)) else f" (got {got!r})"
    return f"{path}:{line}:{col}: {field}: {message}{got_text}"


#: A descriptor is a page of YAML; anything larger is not one (and must not be parsed at all).
MAX_DESCRIPTOR_BYTES = 256 * 1024


class _StrictLoader(yaml.SafeLoader):
    """yaml.SafeLoader that refuses a key given twice in one mapping (PyYAML keeps the last one silently)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[object, yaml.Node] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.get(key)
            except TypeError:  # an unhashable key; SafeLoader reports it
                continue
            if first is not None:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r} (first at line {first.start_mark.line + 1})", key_node.start_mark)
            seen[key] = key_node
        return super().construct_mapping(node, deep=deep)


def parse_yaml(text: str, where: str | Path) -> tuple[object, yaml.Node | None]:
    """(data, node tree) of YAML text from one parse (safe tags only, duplicate keys refused); DescriptorError
    `where:line:col: (document): ...` on any problem."""
    if len(text) > MAX_DESCRIPTOR_BYTES:
        raise DescriptorError(f"{where}:1:1: (document): {len(text)} characters; a descriptor is at most "
                              f"{MAX_DESCRIPTOR_BYTES} bytes")
    loader = _StrictLoader(text)
    try:
        root = loader.get_single_node()
        data = loader.construct_document(root) if root is not None else None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        position = f"{mark.line + 1}:{mark.column + 1}" if mark is not None else "1:1"
        problem = getattr(exc, "problem", None) or str(exc)
        raise DescriptorError(f"{where}:{position}: (document): invalid YAML: {problem}") from None
    finally:
        loader.dispose()
    return data, root


def read_yaml(path: Path) -> tuple[object, yaml.Node | None]:
    """Parse a YAML descriptor file safely (size cap checked before reading); errors are one DescriptorError line."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_DESCRIPTOR_BYTES:
            raise DescriptorError(f"{path}:1:1: (document): {size} bytes; a descriptor is at most "
                                  f"{MAX_DESCRIPTOR_BYTES} bytes")
        with open(path, encoding="utf-8") as handle:
            text = handle.read(MAX_DESCRIPTOR_BYTES + 1)
    except OSError as exc:
        raise DescriptorError(f"{path}: cannot read descriptor ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise DescriptorError(f"{path}:1:1: (document): not UTF-8 text") from None
    return parse_yaml(text, path)


def load_model(path: Path, model: type[M]) -> M:
    """Validate one YAML file against a descriptor model; every problem is one `file:line:col` line."""
    data, root = read_yaml(path)
    return validate_parsed(data, root, model, path)


def validate_parsed(data: object, root: yaml.Node | None, model: type[M], where: str | Path) -> M:
    """Validate parsed YAML (`parse_yaml`) against a descriptor model; every problem is one `where:line:col` line."""
    if not isinstance(data, dict):
        raise DescriptorError(f"{where}:1:1: (document): expected a mapping of {model.__name__} fields (got {type(data).__name__})")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        problems = [_format_problem(Path(where), root, error) for error in exc.errors()]
        raise DescriptorError("\n".join(problems), problems) from None


def load_airport(path: Path) -> Airport:
    """Load and validate `airports/<ICAO>.yaml`."""
    return load_model(Path(path), Airport)


def load_camera(path: Path) -> Camera:
    """Load and validate `cameras/<ICAO>/<camera-id>.yaml` (cross-file checks live in the Registry)."""
    return load_model(Path(path), Camera)


def descriptor_sha256(descriptor: BaseModel) -> str:
    """Content hash of a validated descriptor (canonical JSON), so models and bundles can name what they were made for."""
    canonical = json.dumps(descriptor.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()


def field_position(path: Path, loc: tuple[object, ...]) -> str:
    """`file:line:col` of a field, for cross-file errors raised after validation."""
    _, root = read_yaml(path)
    node, _ = _node_at(root, loc)
    if node is None:
        return f"{path}:1:1"
    return f"{path}:{node.start_mark.line + 1}:{node.start_mark.column + 1}"
