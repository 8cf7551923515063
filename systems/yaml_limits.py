"""Limits a YAML document must keep before anything builds it.

:func:`check_yaml_text` composes the document's node graph with PyYAML's
safe composer (libyaml's when installed; no Python objects are built),
then walks it once: a node
reached through an alias counts as many times as it is reached, so an
"alias bomb" (a few KB whose anchors expand to billions of nodes) is
refused in milliseconds instead of hanging whatever walks the expanded
value.  Duplicate mapping keys, which PyYAML silently resolves to the last,
are refused naming the key.
"""

from __future__ import annotations

import yaml

MAX_BYTES = 256_000
"""Largest YAML file read [bytes]: the biggest shipped scenario is 6 KB, and
Drake's (pure Python) reader takes about 1 s per 100 KB."""
MAX_NODES = 100_000
"""Most nodes a document may hold once its aliases are expanded; a pass
plan of 1000 passes of 10 legs is 33 000."""
MAX_DEPTH = 64
"""Deepest nesting of collections; a scenario file nests 5 deep."""


_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""libyaml's composer where PyYAML has it: 500 times faster on a 160 KB file
(3 ms against 1.4 s), so that a long file is refused at once too."""


class YamlLimitError(ValueError):
    """A YAML document that breaks a limit or holds a duplicate key."""


def check_yaml_text(
    text: str,
    source: str,
    *,
    max_bytes: int = MAX_BYTES,
    max_nodes: int = MAX_NODES,
    max_depth: int = MAX_DEPTH,
) -> None:
    """Raise :class:`YamlLimitError` (naming ``source``) unless ``text`` is
    one YAML document within the limits and without duplicate keys; a
    syntax error is a ``yaml.YAMLError``."""
    size = len(text.encode("utf-8", errors="replace"))
    if size > max_bytes:
        raise YamlLimitError(
            f"{source}: {size} bytes; a YAML file here may hold at most {max_bytes}"
        )
    try:
        root = yaml.compose(text, Loader=_LOADER)
    except RecursionError:
        raise YamlLimitError(
            f"{source}: nested too deeply; at most {max_depth} levels"
        ) from None
    if root is not None:
        _Walk(source, max_nodes, max_depth).count(root, 1, "")


class _Walk:
    def __init__(self, source, max_nodes, max_depth):
        self.source = source
        self.max_nodes = max_nodes
        self.max_depth = max_depth
        self.sizes: dict[int, int] = {}

    def count(self, node, depth: int, key: str) -> int:
        """Expanded size of ``node``: each distinct node is walked once and
        its size remembered, so aliases cost nothing to count."""
        known = self.sizes.get(id(node))
        if known is not None:
            return self._add(known, key)
        if depth > self.max_depth:
            raise YamlLimitError(
                f"{self.source}: {key or 'the document'} is nested more than "
                f"{self.max_depth} levels deep"
            )
        total = 1
        if isinstance(node, yaml.MappingNode):
            seen = set()
            for key_node, value_node in node.value:
                name = key_node.value if isinstance(key_node, yaml.ScalarNode) else "?"
                where = f"{key}.{name}" if key else str(name)
                if isinstance(key_node, yaml.ScalarNode):
                    if name in seen:
                        raise YamlLimitError(
                            f"{self.source}: duplicate key {where} (line "
                            f"{key_node.start_mark.line + 1}); each key may "
                            "appear once"
                        )
                    seen.add(name)
                total += self.count(value_node, depth + 1, where)
                total = self._add(total, key)
        elif isinstance(node, yaml.SequenceNode):
            for index, item in enumerate(node.value):
                total += self.count(item, depth + 1, f"{key}[{index}]")
                total = self._add(total, key)
        self.sizes[id(node)] = total
        return total

    def _add(self, total: int, key: str) -> int:
        if total > self.max_nodes:
            raise YamlLimitError(
                f"{self.source}: {key or 'the document'} expands (through its "
                f"aliases) to more than {self.max_nodes} nodes; a scenario file "
                f"may hold at most {self.max_nodes}"
            )
        return total
