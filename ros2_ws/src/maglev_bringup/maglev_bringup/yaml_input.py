"""YAML files of run settings and fault schedules, read the same way (no rclpy).

One loader (:class:`RunYamlLoader`, a SafeLoader) for ``--config`` and ``--faults``:
``1e-3`` is a number (YAML 1.1 would read a string), a key given twice in one mapping is an
error naming both lines, and anchors and aliases may not expand to more than
``MAX_VALUES`` values (a "billion laughs" file is refused before anything walks or prints
it). Every error is a ParameterError naming the file (and the line where YAML says one).
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from maglev_sim.parameters import ParameterError

MAX_VALUES = 100_000   # values a run-settings file may expand to (aliases counted each time they are used)


class RunYamlLoader(yaml.SafeLoader):
    """SafeLoader for run settings: ``1e-3`` is a number (YAML 1.1 reads it as a string),
    and a key given twice in one mapping is an error (SafeLoader keeps the last silently)."""

    yaml_implicit_resolvers = {k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                try:
                    key = self.construct_object(key_node, deep=True)
                    hash(key)
                except (TypeError, yaml.YAMLError):
                    continue  # SafeLoader reports an unhashable key itself
                line = key_node.start_mark.line + 1
                if key in seen:
                    raise _DuplicateKey(f"key {_short(key)} appears twice (lines {seen[key]} and {line}): "
                                        "expected each setting once")
                seen[key] = line
        return super().construct_mapping(node, deep=deep)


class _DuplicateKey(Exception):
    pass


RunYamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def _short(value: Any) -> str:
    from maglev_sim.parameters import short_repr
    return short_repr(value)


def expanded_size(node: yaml.Node, limit: int = MAX_VALUES) -> int:
    """How many values the composed document expands to, counting a node once per use (an
    alias repeats what it names); stops counting past ``limit``."""
    memo: dict[int, int] = {}

    def size(n: yaml.Node) -> int:
        key = id(n)
        if key in memo:
            return memo[key]
        memo[key] = 1            # a recursive alias counts once (SafeLoader refuses it anyway)
        total = 1
        if isinstance(n, yaml.SequenceNode):
            for child in n.value:
                total += size(child)
                if total > limit:
                    break
        elif isinstance(n, yaml.MappingNode):
            for k, v in n.value:
                total += size(k) + size(v)
                if total > limit:
                    break
        memo[key] = total
        return total
    return size(node)


def load_yaml(path: str | Path, what: str, noun: str) -> Any:
    """The YAML document of ``path`` (``what``: what it should hold, ``noun``: what it is, for
    the errors). Raises ParameterError."""
    try:
        with open(path, encoding="utf-8") as stream:
            loader = RunYamlLoader(stream)
            try:
                node = loader.get_single_node()
                if node is None:
                    return None
                n = expanded_size(node)
                if n > MAX_VALUES:
                    raise ParameterError(f"{path}: the YAML expands to more than {MAX_VALUES:,} values (anchors and "
                                         "aliases that repeat each other): expected " + what)
                return loader.construct_document(node)
            finally:
                loader.dispose()
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        raise ParameterError(f"{path}: not valid YAML{where}: {getattr(err, 'problem', err)}") from None
    except _DuplicateKey as err:
        raise ParameterError(f"{path}: {err}") from None
    except UnicodeDecodeError as err:
        raise ParameterError(f"{path}: not a text file (byte {err.start} is not UTF-8): expected {what}") from None
    except OSError as err:
        raise ParameterError(f"{path}: cannot read the {noun}: {err.strerror}") from None


def read_yaml_mapping(path: str | Path) -> dict[str, Any]:
    """A YAML file of run settings as a mapping. Raises ParameterError naming the file and line."""
    raw = load_yaml(path, "a YAML mapping of run settings", "run config")
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise ParameterError(f"{path}: expected a YAML mapping of run settings (key: value), got "
                             f"{type(raw).__name__}")
    return raw


def read_yaml_list_or_key(path: str | Path, key: str) -> list:
    """A YAML file holding a list, or a mapping with that list under ``key`` (a fault schedule)."""
    raw = load_yaml(path, f"a list of {key} (or a mapping with '{key}:')", "fault schedule" if key == "faults" else key)
    if isinstance(raw, dict) and key in raw:
        raw = raw[key]
    if not isinstance(raw, list):
        raise ParameterError(f"{path}: expected a list of {key} (or a mapping with '{key}:')")
    return raw
