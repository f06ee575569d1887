import os
import subprocess
import sys

LASERCAL = [sys.executable, "-m", "lasercal"]


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*LASERCAL, *args], capture_output=True, text=True, timeout=60)


def test_usage_errors_are_one_line_and_exit_2():
    for args, text in ((("simulate", "paper_fig11", "--time-limit", "inf"), "--time-limit"),
                       (("reconstruct",), "Missing argument"),
                       (("no-such-command",), "No such command")):
        res = _run(*args)
        assert res.returncode == 2, res.stderr
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error:") and text in lines[0]


def test_bare_command_and_version_exit_0():
    res = _run()
    assert res.returncode == 0 and "Usage" in res.stdout
    res = _run("--version")
    assert res.returncode == 0 and res.stdout.startswith("lasercal ")


def test_help_paragraphs_wrap_at_the_terminal_not_at_the_docstring():
    # the docstring breaks "per planner" / "with 95 % Wilson intervals" across two lines
    res = subprocess.run([*LASERCAL, "evaluate", "--help"], capture_output=True, text=True,
                         timeout=60, env={**os.environ, "COLUMNS": "200"})
    assert res.returncode == 0
    assert any("per planner with 95 % Wilson intervals" in line for line in res.stdout.splitlines())
