"""What every command shares: one-line errors, progress bars, JSON output, quiet mode.

The error convention lives here, in :func:`handle_errors`, which ``cli/main.py`` wraps around
every command: a lasercal error or an OS error becomes one line on stderr and exit code 2;
anything else is a bug and keeps its traceback. :func:`report_warnings` prints lasercal's own
warnings; other libraries' (matplotlib's, numpy's, open3d's) go to :mod:`logging` at debug
level. Text that comes from the user (file names in messages, progress labels) is escaped, so a
``[bold]`` in a file name is printed as it is.

Exit codes: 0 the run produced what it promised; 2 an error (one line on stderr; a command that
writes a folder leaves the previous one as it was); 3 ``--strict`` and some input frames were
skipped (``reconstruct``, ``navigate``: the outputs are written); 130 interrupted (Ctrl-C).
"""

from __future__ import annotations

import functools
import inspect
import json
import logging
import sys
import warnings
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from typing import Any, NoReturn, ParamSpec, TypeVar

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from typer.core import TyperCommand, TyperGroup, TyperOption

__all__ = ["Command", "Group", "console", "die", "emit_json", "err_console", "handle_errors",
           "progress", "report_warnings"]

T = TypeVar("T")
P = ParamSpec("P")

console = Console(markup=False)  # stdout carries user text (paths, names): printed as it is
err_console = Console(stderr=True)
_log = logging.getLogger(__name__)


class Command(TyperCommand):
    """A command whose ``--help`` shows no value placeholder, as its other flags show none.

    Its description's paragraphs are reflowed: typer's rich help keeps the docstring's line
    breaks and then wraps at the terminal's width, which leaves half-empty lines.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.help = _reflow(self.help)

    def get_help_option(self, ctx: Any) -> TyperOption | None:  # typer's vendored click Context
        """The ``--help`` option, without typer's ``<bool>`` type column."""
        return _bare(super().get_help_option(ctx))


def _reflow(text: str | None) -> str | None:
    """Each paragraph of a docstring on one line (paragraphs stay apart)."""
    if text is None:
        return None
    return "\n\n".join(" ".join(p.split()) for p in inspect.cleandoc(text).split("\n\n"))


class Group(TyperGroup):
    """A command group whose ``--help`` shows no value placeholder (:class:`Command`)."""

    def get_help_option(self, ctx: Any) -> TyperOption | None:  # typer's vendored click Context
        """The ``--help`` option, without typer's ``<bool>`` type column."""
        return _bare(super().get_help_option(ctx))


def _bare(option: TyperOption | None) -> TyperOption | None:
    if option is not None:
        option.metavar = ""
    return option


def die(err: BaseException | str, code: int = 2) -> NoReturn:
    """Print one line on stderr and exit with ``code``; never a traceback.

    Parameters
    ----------
    err : exception or str
        The message (an exception's text is used as it is: lasercal's errors name the file).
    code : int
        Exit code.
    """
    text = escape(" ".join(str(err).split()))  # file names may contain [markup]
    err_console.print(f"[bold red]error:[/] {text}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


def handle_errors(command: Callable[P, None]) -> Callable[P, None]:
    """Wrap a command so that the errors a user can cause end it with one line and exit 2.

    ``LasercalError`` (bad input, bad arguments, degenerate data), ``OSError`` (missing,
    unreadable or unwritable files) and OpenCV's refusals of the data it is given are the user's
    to fix; Ctrl-C exits 130. Any other exception is a bug in lasercal and propagates with its
    traceback.

    Parameters
    ----------
    command : callable
        A typer command function.

    Returns
    -------
    callable
        The same command, with the same signature (typer reads it through ``__wrapped__``).
    """
    import cv2

    from lasercal.errors import LasercalError

    @functools.wraps(command)
    def run(*args: P.args, **kwargs: P.kwargs) -> None:
        try:
            command(*args, **kwargs)
        except LasercalError as err:
            die(err)
        except OSError as err:
            die(_os_error_text(err))
        except cv2.error as err:
            die(f"OpenCV failed: {str(err).strip().splitlines()[-1]}")
        except KeyboardInterrupt:
            die("interrupted", code=130)

    return run


def _os_error_text(err: OSError) -> str:
    if err.filename is not None and err.strerror:
        return f"{err.filename}: {err.strerror}"
    return str(err)


def emit_json(obj: Any) -> None:
    """Write ``obj`` as JSON on stdout (for ``--json``), numpy values converted.

    Parameters
    ----------
    obj : JSON-able object (numpy scalars and arrays allowed)
    """
    sys.stdout.write(json.dumps(obj, default=_json_default, indent=2) + "\n")


def _json_default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    return str(o)


def progress(items: Iterable[T], *, total: int | None, label: str, quiet: bool) -> Iterator[T]:
    """Iterate with a rich progress bar on stderr (none when ``quiet``).

    Parameters
    ----------
    items : iterable
    total : int or None
        Number of items, if known.
    label : str
        Shown before the bar.
    quiet : bool
        No bar at all.

    Yields
    ------
    The items of ``items``.

    Notes
    -----
    Without a terminal on stderr (a log file, a pipe) there is no bar either: rich cannot draw
    one there, and its transient bar would leave a blank line before the command's output.
    """
    if quiet or not err_console.is_terminal:
        yield from items
        return
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeRemainingColumn())
    with Progress(*columns, console=err_console, transient=True) as bar:
        task = bar.add_task(escape(label), total=total)  # the label may hold a file name
        for item in items:
            yield item
            bar.advance(task)


@contextmanager
def report_warnings(*, quiet: bool, verbose: bool = False) -> Iterator[list[str]]:
    """Collect the warnings of a command; print lasercal's as one line each on stderr.

    A :class:`lasercal.errors.LasercalWarning` is printed (unless ``quiet``) and returned.
    Another library's warning is not the user's to act on: it goes to this module's logger at
    debug level, and is printed, marked with its category, only when ``verbose``.

    Parameters
    ----------
    quiet : bool
        Collect without printing.
    verbose : bool
        Also print other libraries' warnings.

    Yields
    ------
    list of str
        lasercal's warning messages, for the command's summary or JSON.
    """
    from lasercal.errors import LasercalWarning

    messages: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield messages
        finally:
            for w in caught:
                text = " ".join(str(w.message).split())
                if not issubclass(w.category, LasercalWarning):
                    _log.debug("%s from %s:%s: %s", w.category.__name__, w.filename, w.lineno,
                               text)
                    if verbose and not quiet:
                        err_console.print(f"[dim]{w.category.__name__}:[/] {escape(text)}",
                                          highlight=False, soft_wrap=True)
                    continue
                messages.append(text)
                if not quiet:
                    err_console.print(f"[yellow]warning:[/] {escape(text)}", highlight=False,
                                      soft_wrap=True)


def color_text(laser_color: dict[str, Any] | None) -> str:
    """The run's laser colour for a summary line: ``red (auto, from the laser-on/off difference)``.

    Parameters
    ----------
    laser_color : dict or None
        ``ColorChoice.to_json()``, or None when no frame was read.

    Returns
    -------
    str
    """
    if laser_color is None:
        return "-"
    why = {"option": "given", "rig": "from the rig file", "twin": "auto, from the laser-on/off "
           "difference", "chroma": "auto, from the image's colours",
           "fallback": "auto: no stripe seen, red assumed"}[laser_color["source"]]
    return f"{laser_color['color']} ({why})"
