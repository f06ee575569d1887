"""The one way lasercal reads YAML: safe, bounded, alias-free, with line numbers.

Every lasercal file (rig, world, data-set spec, known distances) is read here. PyYAML's safe
loader (libyaml's parser when installed) composes the document; the node tree is then converted
in one pass, so reading takes time linear in the file's size. Three things a hostile file could
use to hang or exhaust the reader are refused with a one-line error naming the file and line:

* anchors and aliases (``&x`` / ``*x``): lasercal files never need them, and aliases are what
  an "alias bomb" or a recursive alias is built from;
* documents over :data:`YAML_MAX_BYTES` bytes;
* nesting deeper than :data:`YAML_MAX_DEPTH` mappings or lists.

The caller passes its own error class (``RigFileError``, ``WorldFileError``, ...), so a bad
file raises the same error as any other problem with that file.
"""

from __future__ import annotations

import gc
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from lasercal.errors import LasercalError

__all__ = ["YAML_MAX_BYTES", "YAML_MAX_DEPTH", "Located", "load_yaml", "loads_yaml",
           "loads_yaml_located", "plain", "read_yaml_text"]

YAML_MAX_BYTES = 10 * 1024 * 1024
YAML_MAX_DEPTH = 32

_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_STR, _SEQ, _MAP = (f"tag:yaml.org,2002:{t}" for t in ("str", "seq", "map"))


@dataclass(frozen=True, eq=False)
class Located:
    """A YAML value with the 1-based line it starts on.

    Attributes
    ----------
    value : dict of Located, list of Located, or a scalar
        Mapping values and list items are themselves :class:`Located`; mapping keys are plain.
    line : int
    """

    value: Any
    line: int


def read_yaml_text(path: str | os.PathLike[str], *, error: type[LasercalError],
                   what: str) -> str:
    """Read a YAML file's text, refusing files over :data:`YAML_MAX_BYTES`.

    Parameters
    ----------
    path : path-like
    error : LasercalError subclass
        Raised for every problem.
    what : str
        What the file is, for the messages ("rig file").

    Returns
    -------
    str
        The text, a leading UTF-8 byte-order mark removed.

    Raises
    ------
    error
        If the file cannot be read, is too large or is not UTF-8.
    """
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read(YAML_MAX_BYTES + 1)   # bounded: also safe on /dev/zero or a FIFO
    except OSError as err:
        raise error(f"{path}: cannot read the {what} ({err.strerror})") from None
    _check_size(len(data), str(path), error)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise error(f"{path}: the {what} is not UTF-8 text (byte {err.start})") from None


def _check_size(n_bytes: int, source: str, error: type[LasercalError]) -> None:
    if n_bytes > YAML_MAX_BYTES:
        raise error(f"{source}: the YAML document is over {YAML_MAX_BYTES // 2**20} MB; "
                    "lasercal files are far smaller")


def load_yaml(path: str | os.PathLike[str], *, error: type[LasercalError], what: str) -> Any:
    """Read a YAML file as plain Python data (dict, list, str, int, float, bool, None).

    Parameters
    ----------
    path : path-like
    error : LasercalError subclass
    what : str
        What the file is, for the messages.

    Returns
    -------
    Any
        ``None`` for an empty document.

    Raises
    ------
    error
        As :func:`read_yaml_text` and :func:`loads_yaml_located`.
    """
    text = read_yaml_text(path, error=error, what=what)
    return loads_yaml(text, source=str(path), error=error)


def loads_yaml(text: str, *, source: str, error: type[LasercalError]) -> Any:
    """Parse YAML text as plain Python data; see :func:`loads_yaml_located`.

    Parameters
    ----------
    text : str
    source : str
        The name used in messages (usually the path).
    error : LasercalError subclass

    Returns
    -------
    Any
    """
    root = loads_yaml_located(text, source=source, error=error)
    return None if root is None else plain(root)


def loads_yaml_located(text: str, *, source: str, error: type[LasercalError]) -> Located | None:
    r"""Parse YAML text into :class:`Located` values, refusing anchors, aliases and deep nesting.

    Parameters
    ----------
    text : str
    source : str
        The name used in messages (usually the path).
    error : LasercalError subclass

    Returns
    -------
    Located or None
        ``None`` for an empty document.

    Raises
    ------
    error
        ``"{source}:{line}: ..."`` for invalid YAML, an anchor or alias, nesting deeper than
        :data:`YAML_MAX_DEPTH`, a mapping key that is not a scalar, or a tag PyYAML's safe
        loader does not know; ``"{source}: ..."`` for a document over :data:`YAML_MAX_BYTES`.

    Examples
    --------
    >>> from lasercal.errors import ConfigError
    >>> loads_yaml_located("a: [1, 2]", source="x.yaml", error=ConfigError).value["a"].line
    1
    >>> loads_yaml("a: &v 1\nb: *v", source="x.yaml", error=ConfigError)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    lasercal.errors.ConfigError: x.yaml:1: anchors and aliases are not allowed ('&v'); ...
    """
    _check_size(len(text.encode("utf-8", "surrogatepass")), source, error)
    if "&" in text or "*" in text:
        _refuse_anchors(text, source, error)
    loader = _Loader(text)
    # The tree is acyclic (no aliases), so the cycle collector has nothing to find in it; left
    # on, it rescans the growing tree again and again (a 100,000-object world: 4x slower).
    gc_was_on = gc.isenabled()
    gc.disable()
    try:
        root = loader.get_single_node()
        return None if root is None else _Convert(loader, source, error).node(root, 0)
    except yaml.YAMLError as err:
        raise _syntax_error(err, source, error) from None
    except RecursionError:   # the pure-Python composer, where libyaml's depth cap is missing
        raise error(f"{source}: nesting deeper than {YAML_MAX_DEPTH} levels") from None
    finally:
        loader.dispose()
        if gc_was_on:
            gc.enable()


def plain(node: Located) -> Any:
    """The plain Python value of a :class:`Located` tree (the lines dropped).

    Parameters
    ----------
    node : Located

    Returns
    -------
    Any
    """
    v = node.value
    if isinstance(v, dict):
        return {k: plain(c) for k, c in v.items()}
    if isinstance(v, list):
        return [plain(c) for c in v]
    return v


def _syntax_error(err: yaml.YAMLError, source: str, error: type[LasercalError]) -> LasercalError:
    mark = getattr(err, "problem_mark", None)
    line = f":{mark.line + 1}" if mark is not None else ""
    problem = getattr(err, "problem", None)
    return error(f"{source}{line}: not valid YAML" + (f" ({problem})" if problem else ""))


def _refuse_anchors(text: str, source: str, error: type[LasercalError]) -> None:
    """Scan the event stream (aliases are never expanded here) for the first anchor or alias."""
    try:
        for event in yaml.parse(text, Loader=_Loader):
            if isinstance(event, yaml.AliasEvent):
                name = f"*{event.anchor}"
            elif isinstance(event, yaml.NodeEvent) and event.anchor is not None:
                name = f"&{event.anchor}"
            else:
                continue
            raise error(f"{source}:{event.start_mark.line + 1}: anchors and aliases are not "
                        f"allowed ('{name}'); write the value out in full")
    except yaml.YAMLError as err:
        raise _syntax_error(err, source, error) from None


class _Convert:
    """One pass over the composed nodes: scalars constructed once, depth counted."""

    def __init__(self, loader: Any, source: str, error: type[LasercalError]) -> None:
        self.loader, self.source, self.error = loader, source, error
        self.constructors = loader.yaml_constructors

    def scalar(self, node: yaml.ScalarNode) -> Any:
        if node.tag == _STR:
            return node.value
        make = self.constructors.get(node.tag)
        # construct_object raises PyYAML's own error for a tag the safe loader does not know
        return self.loader.construct_object(node) if make is None else make(self.loader, node)

    def node(self, node: yaml.Node, depth: int) -> Located:
        line = node.start_mark.line + 1
        if isinstance(node, yaml.ScalarNode):
            return Located(self.scalar(node), line)
        if depth >= YAML_MAX_DEPTH:
            raise self.error(f"{self.source}:{line}: nesting deeper than {YAML_MAX_DEPTH} "
                             "levels")
        if node.tag not in (_SEQ, _MAP):
            raise self.error(f"{self.source}:{line}: the tag '{node.tag}' is not allowed here")
        if isinstance(node, yaml.SequenceNode):
            return Located([self.node(c, depth + 1) for c in node.value], line)
        out: dict[Any, Located] = {}
        for k, v in node.value:
            if not isinstance(k, yaml.ScalarNode):
                raise self.error(f"{self.source}:{k.start_mark.line + 1}: a mapping key must "
                                 "be a plain value, not a list or mapping")
            out[self.scalar(k)] = self.node(v, depth + 1)
        return Located(out, line)
