"""Every committed result has the command that regenerates it (issue #21 ask 5).

Each file that git tracks under ``results/`` (other than the READMEs and dot files such as a
``.gitignore``) must be named, by its file name or by a glob that matches it, inside a command
block of its folder's README.md or of a parent folder's README.md (a parent names it by its
path from that folder, for example ``cmaes-*/result.json``). A command block is a Markdown code
block (indented by four spaces or fenced) holding at least one command line that starts with
``seattune`` or ``python`` (also ``.venv/bin/...``, after an optional ``nice``); files a
command writes beside the one it names are listed in ``# writes ...`` comment lines of the block.

Every ``seattune`` command in those blocks (and in the READMEs' prose, as `seattune ...`) must
be a real subcommand (a group's subcommand too) and every option it passes one of that
command's options, read from the click command objects; every ``python -m`` module must exist
and its options appear in its ``--help``; every ``python <script>.py`` must exist. So renaming
an option or a command breaks this test. No simulation runs: the test only reads files and the
commands' declarations.
"""

from __future__ import annotations

import contextlib
import fnmatch
import importlib
import importlib.util
import io
import re
import shlex
import subprocess
from functools import lru_cache
from pathlib import Path

import click
import pytest

from seattune.cli import cli

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
GLOBAL_OPTIONS = {"-v", "--verbose", "-q", "--quiet", "-vv"}


def tracked_results() -> list[Path]:
    out = subprocess.run(["git", "ls-files", "results/"], cwd=ROOT, capture_output=True, text=True, check=True)
    return [ROOT / line for line in out.stdout.splitlines() if line]


def code_blocks(text: str) -> list[list[str]]:
    """The Markdown code blocks of a README: fenced ones and runs of lines indented by 4 spaces
    after a blank line (their lines, indentation removed)."""
    blocks, current, fenced, previous_blank = [], None, False, True
    for line in text.splitlines():
        if line.strip().startswith("```"):
            if fenced:
                blocks.append(current)
                current, fenced = None, False
            else:
                if current:
                    blocks.append(current)
                current, fenced = [], True
            continue
        if fenced:
            current.append(line.strip())
        elif line.startswith("    ") and (current is not None or previous_blank):
            current = current if current is not None else []
            current.append(line.strip())
        elif not line.strip() and current is not None:
            current.append("")
        else:
            if current:
                blocks.append(current)
            current = None
        previous_blank = not line.strip()
    if current:
        blocks.append(current)
    return [[ln for ln in b if ln] for b in blocks]


def logical_lines(block: list[str]) -> list[str]:
    """The block's lines with backslash continuations joined."""
    out, pending = [], ""
    for line in block:
        if line.endswith("\\"):
            pending += line[:-1] + " "
        else:
            out.append(pending + line)
            pending = ""
    if pending:
        out.append(pending)
    return out


SEPARATORS = {";", "&&", "&", "|", "||"}
REDIRECTIONS = {">", ">>", "<"}
PROGRAMS = {"seattune": "seattune", ".venv/bin/seattune": "seattune",
            "python": "python", "python3": "python", ".venv/bin/python": "python"}


def commands(line: str) -> list[list[str]]:
    """The commands of one shell line as word lists (split at ;, &&, &, | like a shell, quoted
    words kept whole, redirections and comments dropped), each without a leading ``nice``."""
    lexer = shlex.shlex(line, posix=True, punctuation_chars=";&|<>")
    lexer.whitespace_split = True
    try:
        tokens = list(lexer)
    except ValueError:  # an unbalanced quote: not a command a shell would run
        return []
    out, current = [], []
    i = 0
    while i < len(tokens):
        token = tokens[i]
        if token in SEPARATORS:
            out.append(current)
            current = []
        elif token in REDIRECTIONS:
            i += 1  # and its file
        else:
            current.append(token)
        i += 1
    out.append(current)
    out = [c[1:] if c[:1] == ["nice"] else c for c in out]
    return [c for c in out if c]


def program(words: list[str]) -> str | None:
    """'seattune' or 'python' for a command this test checks, else None."""
    return PROGRAMS.get(words[0]) if words else None


def command_blocks(readme: Path) -> list[list[str]]:
    """The README's code blocks holding at least one seattune or python command."""
    blocks = []
    for block in code_blocks(readme.read_text()):
        lines = logical_lines(block)
        if any(program(cmd) for line in lines for cmd in commands(line)):
            blocks.append(lines)
    return blocks


def readmes() -> list[Path]:
    return sorted(p for p in tracked_results() if p.name == "README.md")


def names_in(blocks: list[list[str]]) -> set[str]:
    """Every word of the blocks that could name a file (quotes, brackets, commas stripped;
    an option's value after '=' too)."""
    words = set()
    for line in (ln for b in blocks for ln in b):
        for word in re.split(r"[\s=,;()`'\"<>]+", line):
            word = word.strip(".:")
            if word and not set(word) <= set("*/."):
                words.add(word)
    return words


def covering(file: Path) -> list[Path]:
    """The READMEs that may name FILE: its own folder's and those of the folders above, up to
    results/."""
    out, folder = [], file.parent
    while True:
        if (folder / "README.md").is_file():
            out.append(folder / "README.md")
        if folder == RESULTS:
            return out
        folder = folder.parent


def is_named(file: Path, readme: Path, words: set[str]) -> bool:
    own = readme.parent == file.parent
    relative = file.relative_to(readme.parent).as_posix()
    from_root = file.relative_to(ROOT).as_posix()
    for word in words:
        if fnmatch.fnmatchcase(relative, word) or fnmatch.fnmatchcase(from_root, word):
            return True
        if own and "/" not in word and fnmatch.fnmatchcase(file.name, word):
            return True
    return False


@lru_cache(maxsize=None)
def words_of(readme: Path) -> frozenset:
    return frozenset(names_in(command_blocks(readme)))


def test_the_rule_finds_files_and_commands():
    """The parser on a known README text: an indented block, a fenced block, a continuation,
    a comment naming written files; prose and non-command blocks do not count."""
    text = ("Intro `x.csv` in prose.\n\n    make all   # y.csv\n\nMore.\n\n"
            "    nice python -m pkg.mod --out a \\\n        --table a/b_*.json\n    # writes c.png, d.csv\n\n"
            "```\n.venv/bin/seattune pareto f.csv --out o\n```\n")
    blocks = [logical_lines(b) for b in code_blocks(text)]
    kept = [b for b in blocks if any(program(c) for ln in b for c in commands(ln))]
    words = names_in(kept)
    assert {"a/b_*.json", "c.png", "d.csv", "f.csv"} <= words
    assert "x.csv" not in words and "y.csv" not in words


def test_every_committed_result_is_named_in_a_command_block():
    # README.md itself, and dot files (git's own configuration, e.g. a .gitignore), are not results
    files = [f for f in tracked_results() if f.name != "README.md" and not f.name.startswith(".")]
    assert len(files) > 100  # the committed results are there to check
    missing = [f.relative_to(ROOT).as_posix() for f in files
               if not any(is_named(f, r, words_of(r)) for r in covering(f))]
    assert not missing, ("committed results that no README.md (their folder's or a parent's) names "
                         f"in a seattune/python command block: {missing}")


def inline_commands(readme: Path) -> list[str]:
    """The README's inline code spans that are seattune commands (`seattune tune ...` in prose),
    joined over line breaks."""
    text = " ".join(readme.read_text().split())
    return [span for span in re.findall(r"`([^`]+)`", text) if span.startswith("seattune ")]


def commands_of(name: str) -> list[tuple[Path, list[str]]]:
    """(README, words) of every NAME command ('seattune' or 'python') in the READMEs: in their
    code blocks, and the seattune commands in their prose."""
    lines = [(r, line) for r in readmes() for b in command_blocks(r) for line in b]
    lines += [(r, span) for r in readmes() for span in inline_commands(r)]
    return [(r, cmd) for r, line in lines for cmd in commands(line) if program(cmd) == name]


def case_id(value) -> str:
    return value.relative_to(ROOT).as_posix() if isinstance(value, Path) else " ".join(value)[:70]


def options_of(command: click.Command) -> set[str]:
    return {o for p in command.params for o in (*p.opts, *p.secondary_opts)} | {"-h", "--help"}


def option_words(words: list[str]) -> list[str]:
    """The options among a command's words: --name (value after '=' dropped) and -x, not
    negative numbers and not a redirection."""
    out = []
    for w in words:
        if w.startswith("-") and not re.fullmatch(r"-[\d.]+(e-?\d+)?", w):
            out.append(w.split("=", 1)[0])
    return out


def seattune_problem(cmd: list[str]) -> str | None:
    """What is wrong with a ``seattune ...`` command (no such subcommand or option), or None."""
    words = [w for w in cmd[1:] if w not in GLOBAL_OPTIONS]
    command: click.Command = cli
    path = ["seattune"]
    while isinstance(command, click.Group):
        if not words or words[0] not in command.commands:
            return f"{' '.join(path)} has no subcommand {words[:1]}"
        path.append(words[0])
        command, words = command.commands[words[0]], words[1:]
    unknown = sorted(set(option_words(words)) - options_of(command))
    return f"{' '.join(path)} has no option(s) {unknown}" if unknown else None


@lru_cache(maxsize=None)
def module_help(module: str) -> str:
    """A module's argparse --help text, from its main(argv) (nothing else runs)."""
    main = importlib.import_module(module).main
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        try:
            main(["--help"])
        except SystemExit:
            pass
    return out.getvalue()


def python_problem(cmd: list[str]) -> str | None:
    """What is wrong with a ``python ...`` command (no such module, option or script), or None."""
    words = cmd[1:]
    if words[0] == "-c":
        return None  # inline code: its imports are the code's own
    if words[0] == "-m":
        module = words[1]
        if importlib.util.find_spec(module) is None:
            return f"no module {module}"
        text = module_help(module)
        unknown = sorted(o for o in set(option_words(words[2:])) if not re.search(re.escape(o) + r"(?![\w-])", text))
        return f"{module} has no option(s) {unknown}" if unknown else None
    return None if (ROOT / words[0]).is_file() else f"no script {words[0]}"


def test_the_checks_tell_a_wrong_command():
    """Known commands pass; a misspelt subcommand, group subcommand, option or module fails."""
    ok = ["seattune", "pareto", "a.csv", "--out", "o", "--no-paper-designs"]
    assert seattune_problem(ok) is None
    assert seattune_problem(["seattune", "-v", "validate", "neck-fit", "--t1-accel", "a", "--out", "o"]) is None
    assert "no option(s) ['--outt']" in seattune_problem(["seattune", "pareto", "a.csv", "--outt", "o"])
    assert "no subcommand ['paretto']" in seattune_problem(["seattune", "paretto"])
    assert "seattune validate has no subcommand ['neckfit']" in seattune_problem(["seattune", "validate", "neckfit"])
    assert seattune_problem(["seattune", "evaluate", "--pulses=SN16", "--out", "x.csv"]) is None
    assert "'--pulse'" in seattune_problem(["seattune", "evaluate", "--pulse=SN16"])
    assert python_problem(["python", "-m", "seattune.benchmarks.seeds", "--out", "o", "--summary-only"]) is None
    assert "['--summary']" in python_problem(["python", "-m", "seattune.benchmarks.seeds", "--summary"])
    assert "no module" in python_problem(["python", "-m", "seattune.benchmarks.nothing_here"])
    assert "no script" in python_problem(["python", "results/nothing_here.py"])


def test_the_naming_rule():
    """A file is named by its own folder's README by name or glob; a parent's README must give
    its path from the parent's folder (a bare file name there would be ambiguous)."""
    file = RESULTS / "pareto" / "with_recliner" / "fronts.png"
    own, parent = file.parent / "README.md", RESULTS / "pareto" / "README.md"
    assert is_named(file, own, {"fronts.png"}) and is_named(file, own, {"*.png"})
    assert not is_named(file, own, {"front.png"})
    assert not is_named(file, parent, {"fronts.png"})
    assert is_named(file, parent, {"with_recliner/fronts.png"}) and is_named(file, parent, {"*/fronts.png"})
    assert is_named(file, parent, {"results/pareto/with_recliner/fronts.png"})


@pytest.mark.parametrize("readme,cmd", commands_of("seattune"), ids=case_id)
def test_seattune_commands_in_the_readmes_exist(readme, cmd):
    problem = seattune_problem(cmd)
    assert problem is None, f"{readme.relative_to(ROOT)}: `{' '.join(cmd)}`: {problem}"


@pytest.mark.parametrize("readme,cmd", commands_of("python"), ids=case_id)
def test_python_commands_in_the_readmes_exist(readme, cmd):
    problem = python_problem(cmd)
    assert problem is None, f"{readme.relative_to(ROOT)}: `{' '.join(cmd)}`: {problem}"
