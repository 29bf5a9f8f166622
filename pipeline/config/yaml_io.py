"""YAML text -> a mapping: a safe loader that refuses duplicate keys, errors as ConfigError."""
from __future__ import annotations

import yaml

from pipeline.config.values import check_mapping
from pipeline.errors import ConfigError

#: most nodes a config may have with its aliases expanded (the paper's has a few hundred;
#: an axis may have 100,000 values): an alias bomb is refused while it is being read
MAX_NODES = 250_000


class _TooLarge(Exception):
    """The document has more than MAX_NODES nodes once its aliases are expanded."""


class _UniqueKeyLoader(yaml.SafeLoader):
    """A safe loader that refuses duplicate mapping keys (PyYAML silently keeps the last)
    and documents larger than MAX_NODES nodes with their aliases expanded.

    PyYAML builds an alias as a reference to the anchored node, so reading a "billion
    laughs" is cheap, but every later copy, hash or message expands it. The composer here
    counts each node as it is read: 1, or for an alias the expanded size of its anchor
    (sizes kept per node, so the count costs O(nodes read))."""

    def __init__(self, stream):
        super().__init__(stream)
        self._expanded = 0
        self._sizes: dict[int, int] = {}

    def compose_node(self, parent, index):
        alias = self.check_event(yaml.AliasEvent)
        node = super().compose_node(parent, index)
        if alias:
            size = self._sizes.get(id(node), 1)
        elif isinstance(node, yaml.SequenceNode):
            size = 1 + sum(self._sizes.get(id(n), 1) for n in node.value)
        elif isinstance(node, yaml.MappingNode):
            size = 1 + sum(self._sizes.get(id(k), 1) + self._sizes.get(id(v), 1)
                           for k, v in node.value)
        else:
            size = 1
        self._sizes[id(node)] = size
        self._expanded += 1 if not alias else size
        if self._expanded > MAX_NODES:
            raise _TooLarge
        return node


def _construct_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode, deep: bool = False):
    loader.flatten_mapping(node)
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        if isinstance(key, (list, dict)):
            raise yaml.constructor.ConstructorError(
                None, None, f"a mapping key that is a {type(key).__name__} ({key!r}); keys are "
                "plain names", key_node.start_mark)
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
    except _TooLarge:
        raise ConfigError("", f"the document has more than {MAX_NODES:,} values with its "
                          "aliases (*name) expanded", expected="a config that repeats "
                          "anchored blocks a bounded number of times", source=source) from None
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
