"""The one YAML reading of every file the tools read: numbers as YAML 1.2, no duplicate key.

PyYAML resolves plain scalars by YAML 1.1, in which ``3.5e1`` and ``1.0e6``
are strings (a 1.1 float needs a dot and a signed exponent) while ``1:30``
is the integer 90 and ``017`` is 15.  ROS 2 reads a ``--params-file`` as
numbers the way YAML 1.2 does, so a file that a node accepts would be
refused (or misread) by the tools.  :class:`Yaml12Loader` is PyYAML's safe
loader with the YAML 1.2 core schema's integer and float resolvers (and
the booleans of YAML 1.1, which ROS 2 reads too: ``true``, ``yes``,
``on``, ...), and it refuses a mapping that gives one key twice (PyYAML
keeps the last value silently):

.. code-block:: python

    yaml.load(text, Loader=Yaml12Loader)

raises :class:`DuplicateKeyError` (a ``yaml.YAMLError``, its ``key`` and
the ``line`` of each) for a repeated key.
"""

from __future__ import annotations

import re
from typing import Any

import yaml
from yaml.constructor import ConstructorError
from yaml.nodes import MappingNode, Node

__all__ = ["DuplicateKeyError", "Yaml12Loader", "load_yaml"]

_INT_TAG = "tag:yaml.org,2002:int"
_FLOAT_TAG = "tag:yaml.org,2002:float"
_MERGE_TAG = "tag:yaml.org,2002:merge"

_INT = re.compile(r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$")
"""The YAML 1.2 core schema's integers: decimal, ``0o`` octal, ``0x`` hexadecimal."""

_FLOAT = re.compile(
    r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
    r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"
)
"""The YAML 1.2 core schema's floats (an integer is matched by :data:`_INT` first)."""


class DuplicateKeyError(ConstructorError):
    """A mapping of a YAML text gives one key twice.

    Parameters
    ----------
    key
        The repeated key.
    first, line
        The 1-based lines of its first and of its repeated occurrence.
    mark
        Where the repeated key is (``problem_mark``).
    """

    def __init__(self, key: Any, first: int, line: int, mark: yaml.Mark) -> None:
        super().__init__(None, None, f"found the key {key!r} again (first at line {first})", mark)
        self.key = key
        self.first = first
        self.line = line


class Yaml12Loader(yaml.SafeLoader):
    """PyYAML's safe loader reading numbers as YAML 1.2's core schema, refusing duplicate keys."""

    yaml_implicit_resolvers = {
        first: [(tag, regexp) for tag, regexp in resolvers if tag not in (_INT_TAG, _FLOAT_TAG)]
        for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }

    def construct_yaml_int(self, node: Node) -> int:
        """An integer of the YAML 1.2 core schema (``017`` is 17, ``0o17`` is 15)."""
        text = self.construct_scalar(node)
        base, digits = {"0o": (8, text[2:]), "0x": (16, text[2:])}.get(text[:2], (10, text))
        try:
            return int(digits, base)
        except ValueError:
            raise ConstructorError(
                None, None, f"{text!r} is not an integer", node.start_mark
            ) from None

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict[Any, Any]:
        """The mapping of ``node``; :class:`DuplicateKeyError` if it gives a key twice.

        Keys merged in by ``<<`` may be overridden, as YAML's merge key intends.
        """
        if isinstance(node, MappingNode):
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == _MERGE_TAG:
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:
                    continue  # an unhashable key: PyYAML refuses it itself
                line = key_node.start_mark.line + 1
                if first is not None:
                    raise DuplicateKeyError(key, first, line, key_node.start_mark)
                seen[key] = line
        return super().construct_mapping(node, deep)


Yaml12Loader.add_implicit_resolver(_INT_TAG, _INT, list("-+0123456789"))
Yaml12Loader.add_implicit_resolver(_FLOAT_TAG, _FLOAT, list("-+0123456789."))
Yaml12Loader.add_constructor(_INT_TAG, Yaml12Loader.construct_yaml_int)


def load_yaml(text: str) -> Any:
    """The data of a YAML text, read by :class:`Yaml12Loader`; ``yaml.YAMLError`` if malformed."""
    return yaml.load(text, Loader=Yaml12Loader)
