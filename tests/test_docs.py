"""The docs stay true: every relative link in the README and docs/ resolves inside the
repository, and docs/cli.md is the scripts' current --help (rewrite it with
`python tests/test_docs.py`)."""

import ast
import contextlib
import io
import os
import re
import shlex
from pathlib import Path

import pytest

from scripts import eval_script, export_script, train_script
from uavland_jax.cli import parse

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\]\(([^)\s]+)\)")
CLI_DOC = ROOT / "docs" / "cli.md"


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_relative_links_resolve_inside_the_repository(doc):
    for target in LINK.findall(doc.read_text()):
        if "://" in target or target.startswith(("#", "mailto:")):
            continue
        path = (doc.parent / target.split("#")[0]).resolve()
        assert path.exists(), f"{doc.name} links {target}, which does not exist"
        assert ROOT in path.parents, f"{doc.name} links {target}, outside the repository"


def help_text(main) -> str:
    """What `main(["--help"])` prints, at a fixed width."""
    out, width = io.StringIO(), os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "100"
    try:
        with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
            main(["--help"])
    finally:
        os.environ.pop("COLUMNS") if width is None else os.environ.update(COLUMNS=width)
    return "\n".join(line.rstrip() for line in out.getvalue().strip().splitlines())


def cli_reference() -> str:
    parts = ["# Command-line reference\n",
             "Every flag of the three scripts, as their `--help` prints it. `train.py`'s `--ddpg.*` and `--dqn.*`",
             "defaults, and the training mix and filter an algorithm sets, are the chosen `--algo`'s (`python",
             "train.py --help --algo td3` shows TD3's); the defaults below are the default `--algo ddpg-vehicles`'s",
             "(`--help --algo ddpg` shows the paper hybrid's).\n"]
    for name, main in (("train.py", train_script.main), ("eval.py", eval_script.main),
                       ("export.py", export_script.main)):
        parts += [f"## `{name}`\n", "```", help_text(main), "```\n"]
    return "\n".join(parts)


def python_block(doc: Path, heading: str) -> str:
    """The first ```python block under `## heading` in `doc`."""
    section = doc.read_text().split(f"## {heading}\n", 1)[1]
    return section.split("```python\n", 1)[1].split("\n```", 1)[0]


@pytest.mark.nightly
def test_the_readmes_train_from_python_block_runs(tmp_path, monkeypatch, capsys):
    """build -> fit -> load_policy -> Evaluator, as the README shows it, in a fresh folder."""
    monkeypatch.chdir(tmp_path)
    exec(compile(python_block(ROOT / "README.md", "Train from Python"), "README.md", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    assert out[-2].startswith("finished 51200 [{'score': ")  # fit's stop reason, env steps and kept actors
    landing = ast.literal_eval(out[-1])  # the last line: landing per trajectory at sigma 2
    assert set(landing) == {"linear", "circular", "random1", "random2"} and all(0 <= v <= 1 for v in landing.values())
    assert (tmp_path / "runs" / "from_python" / "checkpoints" / "51200").is_dir()


# A documented command: a script and its flags on a code block's line (up to a comment, `&` or
# `&&`), and what its placeholders stand for.
CODE_LINE = re.compile(r"^ {4}.*$", re.MULTILINE)
COMMAND = re.compile(r"python3? ((?:train|eval|export)\.py)([^&#\n]*)")
PLACEHOLDERS = {"NAME": "ddpg", "N": "2", "i": "0"}


def documented_commands() -> list[tuple[str, str, list[str]]]:
    found = []
    for doc in [*DOCS, *sorted(ROOT.glob("pretrained/*/MODEL_CARD.md"))]:
        if doc != CLI_DOC:
            for line in CODE_LINE.findall(doc.read_text()):
                for script, argv in COMMAND.findall(line):
                    found.append((doc.name, script, [PLACEHOLDERS.get(a, a) for a in shlex.split(argv)]))
    return found


def test_every_documented_command_parses(capsys):
    """The flags of every command in the README's and docs' code blocks exist and take the values
    shown (a renamed or removed flag fails here, not in a user's terminal)."""
    parsers = {"train.py": train_script.parse_args, "eval.py": lambda argv: parse(eval_script.EvalArgs, argv),
               "export.py": lambda argv: parse(export_script.ExportArgs, argv)}
    commands = documented_commands()
    assert len(commands) >= 30 and {script for _, script, _ in commands} == set(parsers)
    for doc, script, argv in commands:
        try:
            parsers[script](argv)
        except SystemExit:
            pytest.fail(f"{doc}: {script} {' '.join(argv)}: {capsys.readouterr().err.strip()}")


def flags(text: str) -> list[str]:
    return re.findall(r"^\s*(--[\w.-]+)", text, re.MULTILINE)


def test_cli_reference_is_current():
    """The same flags in the same order (the help's layout depends on the terminal)."""
    expected = flags(cli_reference())
    assert "--ddpg.gamma" in expected and "--dqn.lr" in expected and "--episodes" in expected and "--out" in expected
    assert flags(CLI_DOC.read_text()) == expected, "docs/cli.md is stale: run python tests/test_docs.py"


if __name__ == "__main__":
    CLI_DOC.write_text(cli_reference())
    print(f"wrote {CLI_DOC}")
