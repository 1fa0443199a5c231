"""A newcomer's first commands (issue 20 section 5): the progress bar on a real terminal, a
command piped into ``head``, the committed Pareto fronts re-analysed from their CSVs, labelled
totals, units in CSV columns, and the shipped studies' bounds around the calibrated defaults."""

from __future__ import annotations

import os
import select
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SEATTUNE = str(Path(sys.executable).with_name("seattune"))


# ------------------------------------------------------------------ the progress bar on a terminal
_BAR_SCRIPT = textwrap.dedent("""
    import optuna
    from seattune.optimize._progress import progress_bar
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study()
    study.optimize(lambda t: t.suggest_float("x", 0, 1), n_trials=2)
    bar = progress_bar(study, 4)
    print("bar" if bar is not None else "no bar", flush=True)
    if bar is not None:
        study.optimize(lambda t: t.suggest_float("x", 0, 1), n_trials=1)
        bar.update_from(study)
        bar.close()
""")


def _stderr_on_pty(rows: int, cols: int) -> str:
    """Run the bar script with its standard error on a real pseudo-terminal of ``rows`` x
    ``cols`` (0 x 0 is what os.openpty gives, as under ``script`` with no terminal of its own)."""
    import fcntl
    import struct
    import termios

    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", rows, cols, 0, 0))
    proc = subprocess.Popen([sys.executable, "-c", _BAR_SCRIPT], stdout=subprocess.PIPE, stderr=slave)
    os.close(slave)
    chunks = []
    while True:
        ready, _, _ = select.select([master], [], [], 60)
        if not ready:
            break
        try:
            data = os.read(master, 4096)
        except OSError:  # EIO: the child closed its end
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    out = proc.stdout.read().decode()
    assert proc.wait() == 0
    assert out.strip() == "bar"
    return b"".join(chunks).decode("utf-8", "replace")


@pytest.mark.parametrize("rows, cols", [(0, 0), (24, 80)])
def test_progress_bar_is_drawn_on_a_pseudo_terminal(rows, cols):
    """On a 0 x 0 terminal tqdm computed -1 rows and drew nothing (the bar 'hidden'); now a bar
    with the trial count is drawn on any terminal."""
    text = _stderr_on_pty(rows, cols)
    assert "3/4" in text and "trial" in text and "%|" in text, repr(text)


def test_progress_bar_is_not_drawn_into_a_pipe():
    proc = subprocess.run([sys.executable, "-c", _BAR_SCRIPT], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "no bar"
    assert "trial" not in proc.stderr and "%|" not in proc.stderr


# ------------------------------------------------------------------ output into a closed pipe
def test_output_into_a_closed_pipe_exits_0_without_a_traceback():
    """``seattune pulses list | head -1``: the reader leaves early; the command exits 0 (click
    made it 1) and prints no BrokenPipeError."""
    proc = subprocess.Popen([SEATTUNE, "pulses", "list"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # no reader left: the first write fails with EPIPE
    err = proc.stderr.read().decode()
    assert proc.wait() == 0 and "BrokenPipe" not in err and "Traceback" not in err, err
    shell = subprocess.run(["bash", "-c", f"set -o pipefail; {SEATTUNE} pulses list | head -1"],
                           capture_output=True, text=True, timeout=120)
    assert shell.returncode == 0 and shell.stdout.count("\n") == 1 and "BrokenPipe" not in shell.stderr


def test_pareto_help_shows_percent_signs_once():
    from click.testing import CliRunner

    from seattune.cli import cli

    res = CliRunner().invoke(cli, ["pareto", "--help"])
    assert res.exit_code == 0 and "%%" not in res.output and "100 % of capping" in " ".join(res.output.split())
