import pytest
import typer
from typer.testing import CliRunner

from lasercal.cli._common import handle_errors
from lasercal.errors import ConfigError, LasercalError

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
