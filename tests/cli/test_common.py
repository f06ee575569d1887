import io
import logging
import warnings

import pytest
import typer
from rich.console import Console
from typer.testing import CliRunner

from lasercal.cli._common import handle_errors, progress, report_warnings
from lasercal.errors import ConfigError, LasercalError, LasercalWarning

runner = CliRunner()


def _app(exc: BaseException) -> typer.Typer:
    def command(name: str = "x") -> None:
        """Raise the given exception."""
        raise exc

    app = typer.Typer()
    app.command()(handle_errors(command))
    return app


@pytest.mark.parametrize("exc", [LasercalError("rig.yaml: no laser plane"),
                                 ConfigError("preset: expected default, got 'x'"),
                                 FileNotFoundError(2, "No such file or directory", "rig.yaml")])
def test_user_errors_are_one_line_and_exit_2(exc):
    res = runner.invoke(_app(exc), [])
    assert res.exit_code == 2
    assert res.exception is None or isinstance(res.exception, SystemExit)
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:")
    assert "rig.yaml" in lines[0] or "preset" in lines[0]


def test_a_bug_keeps_its_traceback():
    # a plain ValueError from a bug is not the user's to fix: it must not become a message
    res = runner.invoke(_app(ValueError("index out of range")), [])
    assert res.exit_code == 1 and isinstance(res.exception, ValueError)


def test_ctrl_c_exits_130():
    res = runner.invoke(_app(KeyboardInterrupt()), [])
    assert res.exit_code == 130 and "interrupted" in res.output


def test_markup_in_file_names_is_printed_as_it_is():
    res = runner.invoke(_app(LasercalError("[bold]x.png: unreadable [/x]")), [])
    assert res.exit_code == 2 and "[bold]x.png: unreadable [/x]" in res.output


def test_the_wrapped_command_keeps_its_options():
    def command(count: int = typer.Option(3, help="How many.")) -> None:
        """Print the count."""
        typer.echo(f"count={count}")

    app = typer.Typer()
    app.command()(handle_errors(command))
    res = runner.invoke(app, ["--count", "5"])
    assert res.exit_code == 0 and "count=5" in res.output


def _warn_both(verbose: bool) -> typer.Typer:
    def command(name: str = "x") -> None:
        """Warn as lasercal and as a third-party library would."""
        with report_warnings(quiet=False, verbose=verbose) as messages:
            warnings.warn("[red]a.png: no stripe", LasercalWarning, stacklevel=1)
            warnings.warn("FigureCanvasAgg is non-interactive", UserWarning, stacklevel=1)
        typer.echo(f"messages={messages}")

    app = typer.Typer()
    app.command()(command)
    return app


def test_report_warnings_prints_lasercals_and_logs_the_others(caplog):
    with caplog.at_level(logging.DEBUG, logger="lasercal.cli._common"):
        res = runner.invoke(_warn_both(verbose=False), [])
    assert res.exit_code == 0
    assert "warning: [red]a.png: no stripe" in res.output  # escaped: printed as it is
    assert "FigureCanvasAgg" not in res.output
    assert "messages=['[red]a.png: no stripe']" in res.output
    assert any("UserWarning" in r.getMessage() and "FigureCanvasAgg" in r.getMessage()
               for r in caplog.records)


def test_report_warnings_verbose_shows_the_others():
    res = runner.invoke(_warn_both(verbose=True), [])
    assert res.exit_code == 0
    assert "UserWarning: FigureCanvasAgg is non-interactive" in res.output
    assert "messages=['[red]a.png: no stripe']" in res.output


def _progress_on(monkeypatch, label: str, *, terminal: bool) -> str:
    """What ``progress`` over two items writes on a stderr console that is or is not a tty."""
    from lasercal.cli import _common

    buf = io.StringIO()
    monkeypatch.setattr(_common, "err_console",
                        Console(file=buf, force_terminal=terminal, width=80))
    assert list(progress([1, 2], total=2, label=label, quiet=False)) == [1, 2]
    return buf.getvalue()


def test_progress_labels_are_escaped(monkeypatch):
    assert "[bold]x[/bold].png" in _progress_on(monkeypatch, "[bold]x[/bold].png", terminal=True)


def test_progress_writes_nothing_without_a_terminal(monkeypatch):
    # rich's transient bar would leave a blank line here
    assert _progress_on(monkeypatch, "frames", terminal=False) == ""


def test_stdout_prints_user_text_without_markup(capsys):
    from lasercal.cli._common import console

    console.print("wrote 3 files to [bold]out[/x]")
    assert "[bold]out[/x]" in capsys.readouterr().out
