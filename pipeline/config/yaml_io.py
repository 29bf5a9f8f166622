"""YAML text -> a mapping: a safe loader that refuses duplicate keys, errors as ConfigError."""
from __future__ import annotations

import yaml

from pipeline.config.system import check_mapping
from pipeline.errors import ConfigError


class _UniqueKeyLoader(yaml.SafeLoader):
    """A safe loader that refuses duplicate mapping keys (PyYAML silently keeps the last)."""


def _construct_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode, deep: bool = False):
    loader.flatten_mapping(node)
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                                 _construct_mapping)


def parse_yaml(text: str, *, source: str) -> dict:
    """Parse ``text`` into a mapping, or raise ConfigError for syntax errors, empty files and
    nesting too deep for the parser (Python's recursion limit)."""
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 (a SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError("", f"YAML syntax error{where}: {problem}",
                          expected="a valid YAML mapping", source=source) from None
    except RecursionError:
        raise ConfigError("", "the YAML is nested too deeply to load (hundreds of levels of "
                          "lists or mappings)", expected="a config nested a few levels deep",
                          source=source) from None
    if data is None:
        raise ConfigError("", "the file is empty", expected="a mapping with at least "
                          "'name' and 'systems'", source=source)
    return check_mapping(data, "", source=source)
