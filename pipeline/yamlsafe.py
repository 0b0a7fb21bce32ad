"""Reading a YAML config that may be hostile: bounded size, depth and alias expansion, and error messages that
quote at most a short, escaped excerpt of it.

PyYAML's safe loader already refuses tags that build Python objects. What it does not bound is work: an
alias bomb (a 471-byte file whose anchors refer to lists of anchors) expands to hundreds of millions of
values once validated or printed, and 5000 nested brackets exhaust the recursion limit. This loader composes
the node graph with a depth limit, counts the nodes the document holds once every alias is expanded, and only
then builds the Python values. Its errors name the line and column, never the text (a config linked to a
secret file must not print the secret).
"""

from __future__ import annotations

import reprlib
from pathlib import Path

import yaml

from pipeline.errors import ConfigError

MAX_CONFIG_BYTES = 256 * 1024
"""largest config file read [bytes]; the shipped run configs are under 4 kB"""
MAX_DEPTH = 64
"""deepest nesting of mappings and lists [levels]; a run config needs 6"""
MAX_NODES = 100_000
"""most values (scalars, lists, mappings) a config may hold with every alias expanded [nodes]"""

_EXCERPT = reprlib.Repr()
_EXCERPT.maxlevel, _EXCERPT.maxlist, _EXCERPT.maxtuple, _EXCERPT.maxdict = 2, 4, 4, 4
_EXCERPT.maxstring, _EXCERPT.maxother, _EXCERPT.maxlong = 40, 40, 40


def excerpt(value: object, limit: int = 80) -> str:
    """A short, escaped ``repr`` of ``value`` for an error message: nested values and long strings are cut
    (``...``), control characters escaped, and the whole at most ``limit`` characters."""
    text = _EXCERPT.repr(value)
    text = text.encode("ascii", "backslashreplace").decode("ascii")
    return text if len(text) <= limit else text[:limit - 3] + "..."


def clip(text: str, limit: int = 120) -> str:
    """``text`` cut to ``limit`` characters, control and non-ASCII characters escaped (no quotes added)."""
    cut = text if len(text) <= limit else text[:limit - 3] + "..."
    return repr(cut)[1:-1].encode("ascii", "backslashreplace").decode("ascii")


def read_config_text(path: Path, where: str) -> str:
    """The text of config file ``path`` (named ``where`` in messages): a regular file of at most
    :data:`MAX_CONFIG_BYTES` in UTF-8 (a UTF-8 byte-order mark is allowed)."""
    try:
        if not path.is_file():
            raise ConfigError(f"{where}: not a regular file (a run config is a YAML file)")
        with open(path, "rb") as fh:
            data = fh.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{where}: cannot read the config: {exc.strerror or exc}") from None
    if len(data) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{where}: config is larger than {MAX_CONFIG_BYTES // 1024} kB; a run config is a few "
                          f"kB of YAML")
    return decode_config(data, where)


def decode_config(data: bytes, where: str) -> str:
    """``data`` decoded as UTF-8; UTF-16/32 and invalid bytes are errors naming the byte offset."""
    if data[:4] in (b"\xff\xfe\x00\x00", b"\x00\x00\xfe\xff") or data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise ConfigError(f"{where}: config is UTF-16 or UTF-32 text; save it as UTF-8")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{where}: config is not UTF-8 text: byte {exc.start} (0x{data[exc.start]:02x}) "
                          f"is invalid; save it as UTF-8") from None


class _BoundedLoader(yaml.SafeLoader):
    """The safe loader, refusing documents nested deeper than :data:`MAX_DEPTH`."""

    def __init__(self, stream: str):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise _TooDeep(f"line {mark.line + 1}, column {mark.column + 1}: nested deeper than {MAX_DEPTH} "
                               f"levels")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


class _TooDeep(Exception):
    pass


def load_config_yaml(text: str, where: str) -> object:
    """The value of the YAML document ``text`` (``None`` when empty), refusing what :mod:`yaml`'s safe loader
    refuses and anything nested deeper than :data:`MAX_DEPTH` or holding more than :data:`MAX_NODES` nodes
    with aliases expanded. Errors are :class:`ConfigError` naming ``where``, the line and the column."""
    loader = _BoundedLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        size = expanded_size(node)
        if size > MAX_NODES:
            raise ConfigError(f"{where}: config holds more than {MAX_NODES:,} values once its aliases (*name) "
                              f"are expanded; refusing it (an alias bomb?)")
        return loader.construct_document(node)
    except _TooDeep as exc:
        raise ConfigError(f"{where}: not a run config: {exc}") from None
    except yaml.MarkedYAMLError as exc:
        raise ConfigError(f"{where}: not valid YAML: {_yaml_problem(exc)}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{where}: not valid YAML: {excerpt(str(exc))}") from None
    finally:
        loader.dispose()


def expanded_size(node: yaml.Node) -> int:
    """Nodes under ``node`` (itself included) as if every alias were a copy; a node that contains itself
    counts as more than :data:`MAX_NODES`."""
    memo: dict[int, int] = {}

    def size(n: yaml.Node) -> int:
        key = id(n)
        if key in memo:
            if memo[key] < 0:  # still being counted: the node contains itself
                return MAX_NODES + 1
            return memo[key]
        memo[key] = -1
        if isinstance(n, yaml.SequenceNode):
            total = 1 + sum(size(c) for c in n.value)
        elif isinstance(n, yaml.MappingNode):
            total = 1 + sum(size(k) + size(v) for k, v in n.value)
        else:
            total = 1
        memo[key] = min(total, MAX_NODES + 1)
        return memo[key]

    return size(node)


def _yaml_problem(exc: yaml.MarkedYAMLError) -> str:
    """Line, column and the parser's problem, without the snippet of the text it prints under them."""
    mark = exc.problem_mark or exc.context_mark
    at = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    what = exc.problem or exc.context or "malformed"
    return at + excerpt(what, 100).strip("'\"")
