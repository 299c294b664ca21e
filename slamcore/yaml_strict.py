"""The one YAML loader of slamcore: config files, `--set` values and the configs recorded in logs.

Safe YAML (no tags that build Python objects) with the limits a config never needs to exceed, so that a hostile
or broken file is one line (ConfigError, exit 2) and never a traceback, a hang or gigabytes of memory:

- UTF-8 text only (a UTF-16 or binary file names the first bad byte), at most `MAX_BYTES`;
- a key given twice in one mapping is refused (PyYAML would keep the last silently);
- nesting at most `MAX_DEPTH` deep (deeper input overflows the parser's recursion);
- aliases may not expand the document beyond `MAX_NODES` values (a "billion laughs" block);
- a number that Python cannot read (more than 4300 digits) is named.
"""

from __future__ import annotations

from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from slamcore.errors import ConfigError

MAX_BYTES = 1 << 20
MAX_DEPTH = 64
MAX_NODES = 100_000


def _where(node_or_mark: Any) -> str:
    mark = getattr(node_or_mark, "start_mark", node_or_mark)
    return f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""


class MalformedYAMLError(ConfigError):
    """Text that is not YAML at all (a `--set` value that is not YAML is taken as a string instead)."""


class _LimitError(Exception):
    """A limit broken while loading: its message is the reason (the origin is added by `load`)."""


class _Loader(yaml.SafeLoader):
    def __init__(self, stream: str):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Node | None, index: Any) -> Node:
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise _LimitError(f"nested more than {MAX_DEPTH} levels deep{_where(self.peek_event())}")
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, Any] = {}
        for key_node, _ in node.value:
            if isinstance(key_node, ScalarNode) and key_node.tag != "tag:yaml.org,2002:merge":
                key = key_node.value
                if key in seen:
                    raise _LimitError(f"key '{key}' is given twice{_where(key_node)} (first{_where(seen[key])}); "
                                   "keep one")
                seen[key] = key_node
        return super().construct_mapping(node, deep=deep)


def _expanded_size(node: Node, memo: dict[int, int]) -> int:
    """How many values the document holds once every alias is expanded (a shared node counts at each use)."""
    key = id(node)
    if key in memo:
        return memo[key]
    memo[key] = MAX_NODES + 1  # a cycle (an alias to an enclosing node) counts as too big
    if isinstance(node, SequenceNode):
        n = 1 + sum(_expanded_size(v, memo) for v in node.value)
    elif isinstance(node, MappingNode):
        n = 1 + sum(_expanded_size(k, memo) + _expanded_size(v, memo) for k, v in node.value)
    else:
        n = 1
    memo[key] = n = min(n, MAX_NODES + 1)
    return n


def load(text: str | bytes, origin: str) -> Any:
    """The YAML document in `text`, or ConfigError naming `origin`, the problem and the fix."""
    if isinstance(text, bytes):
        if len(text) > MAX_BYTES:
            raise ConfigError(f"{origin}: {len(text)} bytes, more than a config may hold ({MAX_BYTES}); "
                              "is this the right file?")
        try:
            text = text.decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            raise ConfigError(f"{origin}: not UTF-8 text (byte 0x{text[exc.start]:02x} at offset {exc.start}); "
                              "save the file as UTF-8") from None
    if len(text) > MAX_BYTES:
        raise ConfigError(f"{origin}: {len(text)} characters, more than a config may hold ({MAX_BYTES})")
    try:
        loader = _Loader(text)
    except yaml.reader.ReaderError as exc:  # a control character: PyYAML checks the text before parsing it
        line = text.count("\n", 0, exc.position) + 1
        raise ConfigError(f"{origin}: a character YAML does not allow (#x{exc.character:04x}) at line {line}; "
                          "remove it") from None
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        if _expanded_size(node, {}) > MAX_NODES:
            raise _LimitError(f"its aliases expand to more than {MAX_NODES} values; write the values out")
        return loader.construct_document(node)
    except _LimitError as exc:
        raise ConfigError(f"{origin}: {exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise MalformedYAMLError(f"{origin}: malformed YAML{_where(mark)}: {problem}; fix the file") from None
    except ValueError as exc:  # int() of a number with more digits than Python reads
        why = str(exc).split(";")[0]
        raise ConfigError(f"{origin}: a number cannot be read ({why}); write a number Python can hold") from None
    except RecursionError:
        raise ConfigError(f"{origin}: nested too deeply to read") from None
    finally:
        loader.dispose()


__all__ = ["MAX_BYTES", "MAX_DEPTH", "MAX_NODES", "MalformedYAMLError", "load"]
