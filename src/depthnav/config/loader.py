"""The config loader: typed dataclasses from YAML, with ``key.sub=value`` overrides.

Loading is strict: an unknown key, a value of the wrong type or an invalid value raises
:class:`~depthnav.errors.ConfigError` naming the dotted key (``scene.x_range``), one line, so the
command line prints it without a traceback. Each stage's dataclasses live in their own module
(:mod:`~depthnav.config.generate`, :mod:`~depthnav.config.train`, :mod:`~depthnav.config.navigate`)
and each has a ``validate()`` that holds every check a user can trigger.

Two kinds of pair: a :data:`Range` ``[low, high]`` (a scalar means a fixed value, ``low == high``)
and a :data:`Point` ``[x, y]`` (a scalar is refused: ``goal=8`` is not a point).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from pathlib import Path
from typing import Annotated, Any, Iterable, Iterator, Literal, TypeVar, get_args, get_origin, get_type_hints

import yaml

from depthnav.errors import ConfigError

Range = tuple[float, float]
"""A uniform range [low, high]; a scalar in YAML or --set means [value, value]."""

POINT = "point"
Point = Annotated[tuple[float, float], POINT]
"""A point (x, y) in metres; both coordinates must be given."""

T = TypeVar("T")


class LinedDict(dict):
    """A mapping read from a YAML file that knows where it was written: ``line`` is the 1-based
    line of the mapping, ``key_lines`` that of each key."""

    line: int = 0
    key_lines: dict[Any, int] = {}


class LinedList(list):
    """A list read from a YAML file: ``line`` is its 1-based line, ``item_lines`` each item's."""

    line: int = 0
    item_lines: list[int] = []


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a key given twice in one mapping (it keeps the last), whose
    mappings and lists are :class:`LinedDict` and :class:`LinedList` (:func:`key_line` reads them)."""

    def construct_lined_map(self, node: yaml.MappingNode) -> Iterator[LinedDict]:
        data = LinedDict()
        data.line = node.start_mark.line + 1
        yield data
        data.update(self.construct_mapping(node))  # refuses a duplicate key, flattens << merges
        data.key_lines = {self.construct_object(k): k.start_mark.line + 1 for k, _ in node.value}

    def construct_lined_seq(self, node: yaml.SequenceNode) -> Iterator[LinedList]:
        data = LinedList()
        data.line = node.start_mark.line + 1
        data.item_lines = [item.start_mark.line + 1 for item in node.value]
        yield data
        data.extend(self.construct_sequence(node))

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if isinstance(key, (list, dict)):  # unhashable: PyYAML's own error names it
                break
            if key in seen:  # the line of the second one, where the mistake is
                raise ConfigError(f"key '{key}' is given twice (the second at line {key_node.start_mark.line + 1}); "
                                  "keep one")
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor("tag:yaml.org,2002:map", _UniqueKeyLoader.construct_lined_map)
_UniqueKeyLoader.add_constructor("tag:yaml.org,2002:seq", _UniqueKeyLoader.construct_lined_seq)
yaml.SafeDumper.add_representer(LinedDict, yaml.representer.SafeRepresenter.represent_dict)  # written back as read
yaml.SafeDumper.add_representer(LinedList, yaml.representer.SafeRepresenter.represent_list)


def key_line(data: Any, keys: tuple[Any, ...]) -> int:
    """The 1-based line of the key (or list item) at the path ``keys`` (e.g. ``("objects", 2,
    "radius")``) in ``data`` from :func:`read_yaml`; where the path ends early (a key left out),
    the line of the deepest mapping or list it reaches; 0 for data not read from a file."""
    line, node = getattr(data, "line", 0), data
    for key in keys:
        if isinstance(node, LinedDict) and key in node:
            line, node = node.key_lines.get(key, line), node[key]
        elif isinstance(node, LinedList) and isinstance(key, int) and 0 <= key < len(node):
            line, node = node.item_lines[key], node[key]
        else:
            break
    return line


def dotted(keys: tuple[Any, ...]) -> str:
    """The path ``("objects", 2, "radius")`` as a user writes it: ``objects[2].radius``."""
    return "".join(f"[{k}]" if isinstance(k, int) else f".{k}" for k in keys).lstrip(".")


def did_you_mean(word: Any, known: Iterable[str]) -> str:
    """``" (did you mean 'x'?)"`` for the known name closest to a misspelt ``word``, else ``""``."""
    close = difflib.get_close_matches(str(word), list(known), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def from_dict(cls: type[T], data: dict[str, Any], prefix: str = "") -> T:
    """Build dataclass ``cls`` from a nested dict, converting each value by the field's type.

    Raises ConfigError naming the dotted key for unknown keys and unconvertible values.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix.rstrip('.') or 'config'} must be a mapping, got {data!r}")
    hints = get_type_hints(cls, include_extras=True)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    kwargs: dict[str, Any] = {}
    renamed = getattr(cls, "RENAMED", {})
    for key, value in data.items():
        if key in renamed:
            raise ConfigError(f"config key '{prefix}{key}' is now '{prefix}{renamed[key]}'; rename it in the "
                              "YAML file or --set")
        if key not in fields:
            raise ConfigError(f"unknown config key '{prefix}{key}'{did_you_mean(key, fields)}; known keys here: "
                              f"{', '.join(sorted(fields))}")
        kwargs[key] = _convert(hints[key], value, f"{prefix}{key}")
    return cls(**kwargs)


def to_dict(cfg: Any) -> dict[str, Any]:
    """The config as plain nested dicts and lists, ready for YAML or JSON."""
    return _listify(dataclasses.asdict(cfg))


def _listify(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _listify(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_listify(v) for v in value]
    return value


def dump_yaml(cfg: Any) -> str:
    """The config as YAML text (the form stored in every artifact)."""
    return yaml.safe_dump(to_dict(cfg), sort_keys=False, default_flow_style=None)


def parse_override(text: str) -> tuple[list[str], Any]:
    """Split ``"scene.n_cans=5"`` into (["scene", "n_cans"], 5), the value parsed as YAML."""
    if "=" not in text:
        raise ConfigError(f"override '{text}' must look like key.sub=value (e.g. scene.n_cans=5)")
    key, raw = text.split("=", 1)
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return key.strip().split("."), value


def merge_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``key.sub=value`` overrides to a nested dict (in place) and return it."""
    for text in overrides:
        path, value = parse_override(text)
        node = data
        for part in path[:-1]:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ConfigError(f"override '{text}': '{part}' is not a section")
            node = child
        node[path[-1]] = value
    return data


def collect_overrides(sets: list[str], **named: Any) -> list[str]:
    """The ``--set`` overrides followed by ``key=value`` for each named option that was given
    (None means not given; True becomes ``true``), so a named flag wins over a --set."""
    out = list(sets)
    given = {text.split("=", 1)[0].strip() for text in sets}
    for key, value in named.items():
        if value is None or value is False:
            continue
        if key in given:
            raise ConfigError(f"--set {key}=... and --{key.replace('_', '-')} both set {key}; give it once")
        out.append(f"{key}={'true' if value is True else value}")
    return out


YAML_KINDS = {
    "config file": ("a YAML config from configs/",
                    "give the keys to change (see configs/), or drop --config to use the defaults"),
    "world file": ("a YAML world file such as configs/worlds/indoor.yaml",
                   "give --world a YAML world file such as configs/worlds/indoor.yaml"),
    "noise file": ("a YAML noise file such as configs/noise/kinect_v1.yaml",
                   "give --noise a YAML noise file such as configs/noise/kinect_v1.yaml"),
}
"""Each kind of settings file: what to pass instead of a bad one, and what to do about an empty one."""


def read_yaml(path: Path, kind: str = "config file") -> dict[str, Any]:
    """The mapping in a YAML settings file of ``kind`` (a key of :data:`YAML_KINDS`), or a
    one-line ConfigError naming that file and what is wrong."""
    instead, when_empty = YAML_KINDS[kind]
    if path.is_dir():
        raise ConfigError(f"{kind} {path} is a directory; pass {instead}")
    if not path.is_file():
        raise ConfigError(f"{kind} {path} does not exist; pass {instead}")
    try:
        loaded = yaml.load(path.read_text(), Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader
    except UnicodeDecodeError:
        raise ConfigError(f"{kind} {path} is not a text file; pass {instead}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{kind} {path} is not valid YAML{at} ({problem})") from None
    except ConfigError as exc:  # a key given twice
        raise ConfigError(f"{kind} {path}: {exc}") from None
    if loaded is None:
        raise ConfigError(f"{kind} {path} is empty; {when_empty}")
    if not isinstance(loaded, dict):
        raise ConfigError(f"{kind} {path} must hold a mapping of keys to values")
    return loaded


def from_settings_file(cls: type[T], data: dict[str, Any], path: Path, prefix: str, base: dict[str, Any],
                       besides: tuple[str, ...] = ()) -> T:
    """``cls`` from the mapping ``data`` that :func:`read_yaml` read from ``path`` (less its keys
    ``besides``, the caller's), over ``base`` (valid values of every field), validated. Each key is
    built and validated on its own first, so a bad one is a one-line ConfigError ``FILE:LINE: ...``
    with the line of that key."""
    own = {key: value for key, value in data.items() if key not in besides}
    for key, value in own.items():
        try:
            _validated(from_dict(cls, {**base, key: value}, prefix))
        except ConfigError as exc:
            raise ConfigError(f"{path}:{key_line(data, (key,))}: {exc}") from None
    try:
        return _validated(from_dict(cls, {**base, **own}, prefix))
    except ConfigError as exc:  # keys that are fine alone and wrong together
        raise ConfigError(f"{path}:{key_line(data, ())}: {exc}") from None


def _validated(cfg: T) -> T:
    validate = getattr(cfg, "validate", None)
    if validate is not None:
        validate()
    return cfg


def load_config(cls: type[T], path: Path | None, overrides: list[str] | None = None) -> T:
    """Load ``cls`` from a YAML file (or its defaults when ``path`` is None), apply overrides,
    validate, and return it."""
    data = read_yaml(path) if path is not None else {}
    merge_overrides(data, overrides or [])
    cfg = from_dict(cls, data)
    validate = getattr(cfg, "validate", None)
    if validate is not None:
        validate()
    return cfg


def _convert(tp: Any, value: Any, key: str) -> Any:
    """``value`` converted to the field type ``tp`` (``key`` names it in errors): dataclasses,
    Literal, list, tuple, Optional and Annotated points here, bool, int, float and str in
    :func:`_convert_scalar`."""
    origin = get_origin(tp)
    if origin is Annotated:
        inner, *extras = get_args(tp)
        if POINT in extras:
            if not isinstance(value, (list, tuple)) or len(value) != 2:
                raise ConfigError(f"{key} must be a point [x, y] in metres; got {value!r}")
        return _convert(inner, value, key)
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value if value is not None else {}, f"{key}.")
    if origin is Literal:
        choices = get_args(tp)
        if value not in choices:
            raise ConfigError(f"{key} must be one of {', '.join(map(str, choices))}; got {value!r}")
        return value
    if origin is list:
        return _convert_list(get_args(tp)[0], value, key)
    if origin is tuple:
        return _convert_tuple(get_args(tp), value, key)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _convert(args[0], value, key)
    return _convert_scalar(tp, value, key)


def _convert_list(item: Any, value: Any, key: str) -> list:
    """A list of ``item``: from a YAML list, a comma-separated string ("3,5,7" from the command
    line) or one number."""
    if isinstance(value, str):
        value = [v for v in value.split(",") if v.strip()]
    if isinstance(value, (int, float)):
        value = [value]
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{key} must be a list like [3, 5, 7]; got {value!r}")
    return [_convert(item, v, key) for v in value]


def _convert_tuple(args: tuple, value: Any, key: str) -> tuple:
    """A tuple of the types ``args``; a scalar for a pair (a range) means a fixed value."""
    if isinstance(value, (int, float, str)) and len(args) == 2:
        value = [value, value]
    if not isinstance(value, (list, tuple)) or len(value) != len(args):
        raise ConfigError(f"{key} must be a list of {len(args)} values like [low, high]; "
                          f"got {value!r}")
    return tuple(_convert(a, v, key) for a, v in zip(args, value))


def _convert_scalar(tp: Any, value: Any, key: str) -> Any:
    """``value`` as a bool (only true or false), an int (a whole number, also written as a float
    or a string), a finite float (YAML reads 1e-3 as a string) or a str; other types as given."""
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{key} must be true or false; got {value!r}")
    if tp is int:
        if isinstance(value, bool):
            raise ConfigError(f"{key} must be an integer; got {value!r}")
        try:
            as_float = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{key} must be an integer; got {value!r}") from None
        if not as_float.is_integer():
            raise ConfigError(f"{key} must be an integer; got {value!r}")
        return int(as_float)
    if tp is float:
        if isinstance(value, bool):
            raise ConfigError(f"{key} must be a number; got {value!r}")
        try:
            result = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{key} must be a number; got {value!r}") from None
        if not math.isfinite(result):
            raise ConfigError(f"{key} must be finite; got {value!r}")
        return result
    if tp is str:
        if isinstance(value, (list, dict)):
            raise ConfigError(f"{key} must be text; got {value!r}")
        return str(value)
    return value


def positive(cfg: Any, name: str, prefix: str) -> None:
    """Refuse ``cfg.name`` unless it is > 0."""
    value = getattr(cfg, name)
    if not value > 0:
        raise ConfigError(f"{prefix}{name} must be positive; got {value}")


def non_negative(cfg: Any, name: str, prefix: str) -> None:
    """Refuse ``cfg.name`` when it is < 0."""
    value = getattr(cfg, name)
    if value < 0:
        raise ConfigError(f"{prefix}{name} must not be negative; got {value}")


def check_range(cfg: Any, name: str, prefix: str, positive: bool) -> None:
    """Refuse an empty range (low > high), and with ``positive`` one that reaches 0 or below."""
    low, high = getattr(cfg, name)
    if low > high:
        raise ConfigError(f"{prefix}{name} [{low}, {high}] is empty; give [low, high] with low <= high")
    if positive and low <= 0:
        raise ConfigError(f"{prefix}{name} [{low}, {high}] must be positive")


def config_path(given: Path | None, stage: str) -> Path | None:
    """The ``--config`` given, else the stage's default ``configs/STAGE.yaml`` when it is present
    (relative to the working directory), else None: the built-in defaults."""
    if given is not None:
        return given
    default = Path("configs") / f"{stage}.yaml"
    return default if default.is_file() else None
