"""YAML text to plain data with line numbers, in bounded time and memory.

``load_yaml`` returns the data (dicts, lists, str, int, float, bool, None) and a ``LineMap``
that gives the source line of any path into the tree (``("blocks", "plant", "params", "p1")``,
``("connections", 3)``), so every later error can name file and line.

Limits (each exceeded one is a ``DiagramError`` at its line): the document's size
(:data:`MAX_CHARS`), its nesting depth (:data:`MAX_DEPTH`, also after expanding aliases), the
number of alias uses (:data:`MAX_ALIASES`) and of nodes, written and after expanding aliases and
merge keys (:data:`MAX_NODES` and :data:`PER_BLOCK` more for each block the document declares
under ``blocks:``, ``node_limit``: a 1000-block diagram loads, a "billion laughs" of nested
aliases stays small), the length of a
number (:data:`MAX_NUMBER_CHARS`, so a 5000-digit integer is refused before it is converted).
A node that contains itself (``&a [*a]``) is refused, as are NUL and other control characters
in texts (tab and newline are allowed) and values that are not plain data (dates, binary, sets).
Merge keys (``<<: *base``) merge as the YAML merge-key spec says: the mapping's own keys win,
and of a list of merged mappings the earlier one wins (PyYAML >= 6.0.5 does the same; 6.0.4
and older let the later one win). A value reached through an alias has
the line of its anchor.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from fmuloop.errors import DiagramError, InputFileError
from fmuloop.input_files import read_input, shown

MAX_CHARS = 1_000_000        #: characters of one document (a diagram is a few thousand)
MAX_DEPTH = 64               #: nesting of mappings and lists (also through aliases)
MAX_ALIASES = 1_000          #: alias uses ``*name`` in one document
#: values after expanding aliases and merge keys: a hand-written diagram has ~500, the start
#: values of an imported SSP system or of a Modelica FMU's parameters can be tens of thousands
MAX_NODES = 100_000
PER_BLOCK = 100              #: more values for each declared block (a block has 5 to 50)
MAX_NUMBER_CHARS = 100       #: characters of one number (digits, sign, exponent)

_INT, _FLOAT = "tag:yaml.org,2002:int", "tag:yaml.org,2002:float"
_MERGE = "tag:yaml.org,2002:merge"
_SEQ, _MAP = "tag:yaml.org,2002:seq", "tag:yaml.org,2002:map"
_PLAIN = (str, int, float, bool, type(None))
#: Unicode's control characters (category Cc: C0, DEL, C1) but tab, newline and CR, which a
#: text may hold (a search, not a loop over a 15 MB hostile text)
_CONTROL = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f]")


class LineMap:
    """Source lines of the nodes of a YAML document, keyed by their path in the tree."""

    def __init__(self, file: str | None):
        self.file = file
        self.lines: dict[tuple, int] = {}
        #: file of a path inherited from an ``extends:`` parent (default: ``self.file``)
        self.files: dict[tuple, str] = {}

    def __deepcopy__(self, memo) -> "LineMap":
        # its own dicts; their keys and values are immutable (paths, lines, file names), so
        # copying them one by one, as deepcopy would, is only slower (a sweep loads every
        # variant in its parent and worker)
        new = memo[id(self)] = LineMap.__new__(LineMap)
        new.__dict__.update(self.__dict__)
        new.lines, new.files = dict(self.lines), dict(self.files)
        return new

    def _nearest(self, path: tuple) -> tuple:
        path = tuple(path)
        while path and path not in self.lines:
            path = path[:-1]
        return path

    def line(self, path: tuple) -> int | None:
        """Line of ``path`` or of its nearest recorded ancestor."""
        return self.lines.get(self._nearest(path))

    def file_of(self, path: tuple) -> str | None:
        return self.files.get(self._nearest(path), self.file)

    def error(self, path: tuple, msg: str, where: str | None = None) -> DiagramError:
        near = self._nearest(path)
        return DiagramError(msg, self.files.get(near, self.file), self.lines.get(near), where)


def control_character(text: str) -> str | None:
    """The first control character of ``text`` other than tab/newline/CR, described as
    ``U+0000 (NUL)``; None if there is none."""
    m = _CONTROL.search(text)
    if m is None:
        return None
    ch = m.group()
    name = {"\x00": "NUL", "\x1b": "ESC", "\x7f": "DEL"}.get(ch, "control character")
    return f"U+{ord(ch):04X} ({name})"


def node_limit(blocks: int) -> int:
    """The values a document declaring ``blocks`` blocks may hold (written or expanded)."""
    return MAX_NODES + PER_BLOCK * max(0, blocks)


class _Limited(yaml.SafeLoader):
    """The safe loader with a depth limit, an alias count and a node count while composing
    (``blocks``: the keys of the top-level ``blocks:`` mapping composed so far)."""

    def __init__(self, text: str, file: str | None):
        super().__init__(text)
        self.file, self.depth, self.aliases, self.nodes = file, 0, 0, 0
        self.blocks, self._in_blocks = 0, False

    def _fail(self, msg: str):
        mark = self.peek_event().start_mark
        raise DiagramError(msg, self.file, mark.line + 1)

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            self.aliases += 1
            if self.aliases > MAX_ALIASES:
                self._fail(f"more than {MAX_ALIASES} aliases (*name); a diagram needs few")
            return super().compose_node(parent, index)
        self.nodes += 1
        if self._in_blocks and self.depth == 2 and index is None:    # a block's name
            self.blocks += 1
        if self.nodes > node_limit(self.blocks):
            self._fail(f"more than {node_limit(self.blocks)} values; a diagram has a few "
                       "hundred, the start values of an imported system some thousands "
                       f"({PER_BLOCK} more per block)")
        if self.check_event(yaml.ScalarEvent):
            return super().compose_node(parent, index)
        self.depth += 1                       # a mapping or a list: one level deeper
        top = self.depth == 2 and isinstance(index, yaml.ScalarNode) and \
            index.value == "blocks" and self.check_event(yaml.MappingStartEvent)
        self._in_blocks |= top
        try:
            if self.depth > MAX_DEPTH:
                self._fail(f"nested more than {MAX_DEPTH} levels deep")
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1
            if top:
                self._in_blocks = False


class _Builder:
    """Turns the composed node graph into plain data, counting nodes (aliases expanded) and
    refusing cycles; merge keys (``<<: *base``) are expanded here, under the same count."""

    def __init__(self, loader: _Limited, lm: LineMap):
        self.loader, self.lm, self.count, self.active = loader, lm, 0, set()
        self.limit = node_limit(loader.blocks)

    def error(self, node: yaml.Node, msg: str, path: tuple = ()) -> DiagramError:
        return DiagramError(msg, self.lm.file, node.start_mark.line + 1,
                            ".".join(map(str, path)) or None)

    def build(self, node: yaml.Node, path: tuple) -> Any:
        self.count += 1
        if self.count > self.limit:
            raise self.error(node, f"more than {self.limit} values after expanding aliases "
                                   "(nested aliases that multiply, a 'billion laughs')")
        if len(path) + 1 > MAX_DEPTH and not isinstance(node, yaml.ScalarNode):
            raise self.error(node, f"nested more than {MAX_DEPTH} levels deep (after expanding "
                                   "aliases)")
        self.lm.lines.setdefault(path, node.start_mark.line + 1)
        if isinstance(node, yaml.ScalarNode):
            return self.scalar(node, path)
        if node.tag not in (_SEQ, _MAP):
            raise self.error(node, f"a {node.tag.rsplit(':', 1)[-1]} ({node.tag}) is not a "
                                   "diagram value; use a plain mapping or list", path)
        if id(node) in self.active:
            raise self.error(node, "recursive YAML: an alias refers to a node that contains it",
                             path)
        self.active.add(id(node))
        try:
            if isinstance(node, yaml.SequenceNode):
                return [self.build(v, path + (i,)) for i, v in enumerate(node.value)]
            return self.mapping(node, path)
        finally:
            self.active.discard(id(node))

    def mapping(self, node: yaml.MappingNode, path: tuple) -> dict:
        merged: dict = {}
        out: dict = {}
        for knode, vnode in node.value:
            if knode.tag == _MERGE:
                sources = vnode.value if isinstance(vnode, yaml.SequenceNode) else [vnode]
                for src in sources:
                    if not isinstance(src, yaml.MappingNode):
                        raise self.error(src, "a merge key '<<' takes a mapping or a list of "
                                              "mappings", path)
                    for k, v in self.build(src, path).items():   # the spec: earlier wins
                        merged.setdefault(k, v)
                continue
            if not isinstance(knode, yaml.ScalarNode):
                raise self.error(knode, "a mapping key must be a plain value (text or number)",
                                 path)
            key = self.scalar(knode, path)
            if key in out:
                raise self.error(knode, f"duplicate key {key!r}", path)
            self.lm.lines[path + (key,)] = knode.start_mark.line + 1
            out[key] = self.build(vnode, path + (key,))
        if merged:
            return {**{k: v for k, v in merged.items() if k not in out}, **out}
        return out

    def scalar(self, node: yaml.ScalarNode, path: tuple) -> Any:
        if node.tag in (_INT, _FLOAT) and len(node.value) > MAX_NUMBER_CHARS:
            raise self.error(node, f"a number of {len(node.value)} characters (at most "
                                   f"{MAX_NUMBER_CHARS})", path)
        value = self.loader.construct_object(node, deep=True)
        if not isinstance(value, _PLAIN):
            raise self.error(node, f"{node.value!r} reads as a {type(value).__name__}, which is "
                                   "not a diagram value (quote it to make it a text)", path)
        if isinstance(value, str):
            bad = control_character(value)
            if bad:
                raise self.error(node, f"a text holds the character {bad}; control characters "
                                       "other than tab and newline are not allowed", path)
        return value


def load_yaml(text: str, file: str | None = None) -> tuple[Any, LineMap]:
    """Parse YAML ``text`` within the limits; every problem is a ``DiagramError`` with the
    line (one line of text)."""
    lm = LineMap(file)
    if len(text) > MAX_CHARS:
        raise DiagramError(f"the document has {len(text)} characters, more than {MAX_CHARS}; a "
                           "diagram or sweep file is a few thousand", file)
    loader = None
    try:
        loader = _Limited(text, file)         # the reader refuses special characters here
        node = loader.get_single_node()
        if node is None:
            raise DiagramError("the file is empty; expected a mapping with 'simulation', "
                               "'blocks' and 'connections'", file, 1)
        return _Builder(loader, lm).build(node, ()), lm
    except yaml.reader.ReaderError as err:
        line = text[:err.position].count("\n") + 1
        raise DiagramError(f"character U+{err.character:04X} is not allowed in YAML"
                           if isinstance(err.character, int) else f"YAML error: {err.reason}",
                           file, line) from err
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        line = mark.line + 1 if mark else None
        raise DiagramError(f"YAML syntax error: {err.problem or err}"
                           + (f" ({err.context})" if err.context else ""), file, line) from err
    except yaml.YAMLError as err:
        raise DiagramError("YAML error: " + " ".join(str(err).split()), file) from err
    except RecursionError as err:          # defence in depth: the depth limit comes first
        raise DiagramError(f"nested too deeply (more than {MAX_DEPTH} levels)", file) from err
    finally:
        if loader is not None:
            loader.dispose()


def read_text(path: str | Path, what: str = "diagram") -> str:
    """The UTF-8 text of ``path``: a regular file (not a folder, FIFO or device) of at most
    ``4 * MAX_CHARS`` bytes (``fmuloop.input_files``), refused before it is read whole."""
    cap = 4 * MAX_CHARS
    try:
        data = read_input(path, f"a {what}", max_bytes=cap)
    except InputFileError as err:
        if err.problem == "no such file":
            raise DiagramError(f"no such {what} file", shown(path)) from err
        if "larger than" in err.problem:
            raise DiagramError(f"the file is larger than {cap} bytes; a {what} file is a few "
                               "thousand", shown(path)) from err
        raise DiagramError(err.problem, shown(path)) from err
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data[:err.start].count(b"\n") + 1
        raise DiagramError(f"the file is not UTF-8 text (byte 0x{data[err.start]:02x})",
                           shown(path), line) from err
