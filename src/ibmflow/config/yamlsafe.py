"""Reading scene YAML without surprises: UTF-8 text only, no duplicate keys, bounded nesting and
bounded expansion of anchors and aliases (a "billion laughs" file is refused before it is built).

Every problem is a ``SceneYAMLError`` with a location ``file:line:column`` and a message.
"""

from __future__ import annotations

import stat
from pathlib import Path
from typing import Any

import yaml
from yaml.composer import ComposerError
from yaml.constructor import ConstructorError
from yaml.nodes import MappingNode, SequenceNode

__all__ = ["SceneYAMLError", "load_text", "read_text", "MAX_DEPTH", "MAX_VALUES", "MAX_BYTES"]

MAX_DEPTH = 64  # nesting of mappings and lists
MAX_VALUES = 1_000_000  # values after anchors and aliases are expanded
MAX_BYTES = 32 * 2**20  # size of a scene file

_MERGE = "tag:yaml.org,2002:merge"


class SceneYAMLError(Exception):
    """A scene file that is not acceptable YAML; ``loc`` is ``file:line:column`` (or the file)."""

    def __init__(self, loc: str, message: str, syntax: bool = False):
        self.loc = loc
        self.message = message
        self.syntax = syntax  # the text does not parse (rather than a refused structure)
        super().__init__(f"{loc}: {message}")


class _Loader(yaml.SafeLoader):
    def __init__(self, text: str, name: str):
        super().__init__(text)
        self.name = name  # marks carry the file name
        self._depth = 0

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise ComposerError(None, None, f"nested deeper than {MAX_DEPTH} levels of "
                                                f"mappings and lists", self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        if isinstance(node, MappingNode):
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == _MERGE:
                    continue  # merged keys may be overridden: that is what << is for
                key = self.construct_object(key_node, deep=True)
                try:
                    hash(key)
                except TypeError:
                    continue  # reported by the constructor
                if key in seen:
                    raise ConstructorError(None, None, f"duplicate key {key!r} (first given at line "
                                                       f"{seen[key] + 1}); give each key once",
                                           key_node.start_mark)
                seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


def _expanded_size(root, limit: int) -> int:
    """Values in the document once every alias is replaced by what it names (capped above
    ``limit``); the shared nodes are counted once each, so this takes time in the nodes written."""
    size: dict[int, int] = {}
    open_: set[int] = set()
    stack = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            open_.discard(key)
            total = 1 + sum(size[id(c)] for c in _children(node))
            size[key] = min(total, limit + 1)
            continue
        if key in size:
            continue
        if key in open_:
            raise ComposerError(None, None, "an alias refers to the mapping or list that holds it "
                                            "(a recursive structure)", node.start_mark)
        open_.add(key)
        stack.append((node, True))
        for c in _children(node):
            if id(c) in open_:
                raise ComposerError(None, None, "an alias refers to the mapping or list that holds "
                                                "it (a recursive structure)", c.start_mark)
            if id(c) not in size:
                stack.append((c, False))
    return size[id(root)]


def _children(node) -> list:
    if isinstance(node, MappingNode):
        return [n for pair in node.value for n in pair]
    if isinstance(node, SequenceNode):
        return list(node.value)
    return []


def _where(name: str, text: str, exc: yaml.YAMLError) -> tuple[str, str]:
    mark = getattr(exc, "problem_mark", None)
    if mark is not None:
        loc = f"{name}:{mark.line + 1}:{mark.column + 1}"
        problem = exc.problem or "not valid YAML"
        context = getattr(exc, "context", None)
        cmark = getattr(exc, "context_mark", None)
        if context and cmark is not None and (cmark.line, cmark.column) != (mark.line, mark.column):
            problem += f" ({context} at line {cmark.line + 1}, column {cmark.column + 1})"
        elif context:
            problem += f" ({context})"
        return loc, problem
    position = getattr(exc, "position", None)
    if position is not None:  # a reader error: a character YAML does not allow
        line = text.count("\n", 0, position) + 1
        column = position - (text.rfind("\n", 0, position) + 1) + 1
        char = getattr(exc, "character", None)
        what = f"character #x{char:04x}" if isinstance(char, int) else "a character"
        return f"{name}:{line}:{column}", f"{what} is not allowed ({getattr(exc, 'reason', '')})"
    return name, str(exc).splitlines()[0] if str(exc) else "not valid YAML"


def load_text(text: str, name: str = "<text>") -> Any:
    """The document in ``text``; ``SceneYAMLError`` naming ``name``, the line and the column."""
    if text.startswith("\ufeff"):
        text = text[1:]
    loader = None
    try:
        try:
            loader = _Loader(text, name)  # the reader checks every character here
            node = loader.get_single_node()
            if node is None:
                return None
            if _expanded_size(node, MAX_VALUES) > MAX_VALUES:
                raise SceneYAMLError(name, f"the document expands to more than {MAX_VALUES} values "
                                           f"through anchors and aliases (&name / *name); refused "
                                           f"before expanding it")
            return loader.construct_document(node)
        except yaml.YAMLError as exc:
            loc, problem = _where(name, text, exc)
            syntax = isinstance(exc, (yaml.scanner.ScannerError, yaml.parser.ParserError,
                                      yaml.reader.ReaderError))
            raise SceneYAMLError(loc, f"not valid YAML: {problem}", syntax) from None
        except RecursionError:
            raise SceneYAMLError(name, "not valid YAML: nested (or merged with <<) too deeply") from None
    finally:
        if loader is not None:
            loader.dispose()


def read_text(path: str | Path) -> str:
    """The text of a scene file: a regular file of at most ``MAX_BYTES`` in UTF-8."""
    p = Path(path)
    try:
        info = p.stat()
    except OSError as exc:
        raise SceneYAMLError(str(p), f"cannot read it: {exc.strerror or exc}") from None
    if stat.S_ISDIR(info.st_mode):
        raise SceneYAMLError(str(p), "is a folder, not a scene file")
    if not stat.S_ISREG(info.st_mode):
        raise SceneYAMLError(str(p), "is not a regular file (a scene is a YAML text file)")
    if info.st_size > MAX_BYTES:
        raise SceneYAMLError(str(p), f"is {info.st_size} bytes; a scene file is at most {MAX_BYTES} "
                                     f"bytes of YAML")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise SceneYAMLError(str(p), f"cannot read it: {exc.strerror or exc}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        column = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        if data.startswith((b"\xff\xfe", b"\xfe\xff")):
            kind = "UTF-16 text"
        elif b"\x00" in data[:8192]:
            kind = "binary data"
        else:
            kind = "text in another encoding"
        raise SceneYAMLError(f"{p}:{line}:{column}",
                             f"not UTF-8 text (byte 0x{data[exc.start]:02x}; this looks like {kind}); "
                             f"a scene is a YAML file in UTF-8") from None
