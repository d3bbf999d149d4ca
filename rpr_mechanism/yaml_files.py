"""The one YAML reading of every file the tools read: numbers as YAML 1.2 and ROS 2 read them.

PyYAML resolves plain scalars by YAML 1.1, in which ``3.5e1`` and ``1.0e6``
are strings (a 1.1 float needs a dot and a signed exponent) while ``1:30``
is the integer 90 and ``2001-12-14`` a date.  ROS 2 reads a
``--params-file`` as YAML 1.2 does (``3.5e1`` is 35.0, ``1:30`` and
``1_000`` are strings), so a file that a node accepts was refused, or read
otherwise, by the tools.  :class:`Yaml12Loader` is PyYAML's safe loader
with the YAML 1.2 core schema's integers and floats, no dates, and the
booleans of YAML 1.1, which ROS 2 takes too (``true``, ``yes``, ``on``,
...).  It refuses, with :class:`RefusedYamlError` (a ``yaml.YAMLError``
whose ``sentence`` names the line):

* a key given twice in one mapping (PyYAML keeps the last value silently);
* an integer that YAML 1.2 and ROS 2 read differently: ``017`` (17 in YAML
  1.2, octal 15 to ROS 2) and ``0o17`` (15 in YAML 1.2, a string to ROS 2).

.. code-block:: python

    load_yaml(text)  # yaml.load(text, Loader=Yaml12Loader)
"""

from __future__ import annotations

import re
from typing import Any

import yaml
from yaml.constructor import ConstructorError
from yaml.nodes import MappingNode, Node

__all__ = ["RefusedYamlError", "Yaml12Loader", "load_yaml"]

_INT_TAG = "tag:yaml.org,2002:int"
_FLOAT_TAG = "tag:yaml.org,2002:float"
_TIMESTAMP_TAG = "tag:yaml.org,2002:timestamp"
_MERGE_TAG = "tag:yaml.org,2002:merge"

_INT = re.compile(r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$")
"""The YAML 1.2 core schema's integers: decimal, ``0o`` octal, ``0x`` hexadecimal."""

_FLOAT = re.compile(
    r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
    r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"
)
"""The YAML 1.2 core schema's floats (an integer is matched by :data:`_INT` first)."""

_LEADING_ZERO = re.compile(r"^[-+]?0[0-9]+$")
"""A decimal integer with a leading zero: octal to ROS 2 (C's strtol), decimal in YAML 1.2."""


class RefusedYamlError(ConstructorError):
    """A YAML text that parses but is refused; ``sentence`` says why, naming the line(s).

    Parameters
    ----------
    sentence
        The reason, without the file's name (``the key 'omega0' is given twice, ...``).
    mark
        Where in the text (``problem_mark``).
    """

    def __init__(self, sentence: str, mark: yaml.Mark) -> None:
        super().__init__(None, None, sentence, mark)
        self.sentence = sentence


class Yaml12Loader(yaml.SafeLoader):
    """PyYAML's safe loader reading numbers as YAML 1.2 and ROS 2 do, refusing duplicate keys."""

    yaml_implicit_resolvers = {
        first: [
            (tag, regexp)
            for tag, regexp in resolvers
            if tag not in (_INT_TAG, _FLOAT_TAG, _TIMESTAMP_TAG)
        ]
        for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }

    def construct_yaml_int(self, node: Node) -> int:
        """An integer of the YAML 1.2 core schema; :class:`RefusedYamlError` where ROS 2 differs."""
        text = self.construct_scalar(node)
        line = node.start_mark.line + 1
        octal = text.startswith("0o")
        if octal or _LEADING_ZERO.match(text):
            value = int(text[2:], 8) if octal else int(text, 10)
            ros = "a string" if octal else "octal"
            raise RefusedYamlError(
                f"{text} at line {line} is {value} in YAML 1.2 but {ros} to ROS 2; "
                "write the integer in decimal without leading zeros",
                node.start_mark,
            )
        try:
            return int(text, 16) if text.startswith("0x") else int(text, 10)
        except ValueError:
            raise RefusedYamlError(
                f"{text!r} at line {line} is not an integer", node.start_mark
            ) from None

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict[Any, Any]:
        """The mapping of ``node``; :class:`RefusedYamlError` if it gives a key twice.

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
                    raise RefusedYamlError(
                        f"the key {key!r} is given twice, at line {first} and at line {line}; "
                        "give each key once",
                        key_node.start_mark,
                    )
                seen[key] = line
        return super().construct_mapping(node, deep)


Yaml12Loader.add_implicit_resolver(_INT_TAG, _INT, list("-+0123456789"))
Yaml12Loader.add_implicit_resolver(_FLOAT_TAG, _FLOAT, list("-+0123456789."))
Yaml12Loader.add_constructor(_INT_TAG, Yaml12Loader.construct_yaml_int)


def load_yaml(text: str) -> Any:
    """The data of a YAML text, read by :class:`Yaml12Loader`; ``yaml.YAMLError`` if refused."""
    return yaml.load(text, Loader=Yaml12Loader)
