"""The README cannot drift: its commands parse with today's CLI and its Python blocks run."""

from __future__ import annotations

import os
import re
import shlex
from pathlib import Path

import pytest

from goalrl.cli import build_parser

README = Path(__file__).resolve().parents[1] / "README.md"
TEXT = README.read_text()


def blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", TEXT, flags=re.S)


def goalrl_commands() -> list[list[str]]:
    cmds = []
    for block in blocks("bash"):
        for line in block.splitlines():
            words = shlex.split(line, comments=True)
            while words and re.match(r"^[A-Z_]+=", words[0]):
                words = words[1:]  # environment assignments
            if words and words[0] == "goalrl":
                cmds.append(words[1:])
    return cmds


@pytest.mark.parametrize("argv", goalrl_commands(), ids=lambda a: " ".join(a[:3]))
def test_readme_command_parses(argv: list[str]) -> None:
    args = build_parser().parse_args(argv)
    assert callable(args.func)


def test_readme_lists_every_recipe() -> None:
    recipes = sorted(p.name for p in README.parent.glob("recipes/[a-z]*.py"))
    listed = sorted(set(re.findall(r"recipes/([a-z_]+\.py)", TEXT)))
    assert listed == recipes


def test_readme_results_section_is_current(tmp_path: Path) -> None:
    from goalrl.core.results import update_readme

    copy = tmp_path / "README.md"
    copy.write_text(TEXT)
    assert not update_readme(copy, README.parent / "results"), "run: python -m goalrl.results"


def test_readme_tables_carry_their_notes_and_provenance() -> None:
    import json

    from goalrl.core.results import provenance_line

    section = TEXT.split("<!-- results:begin", 1)[1].split("<!-- results:end -->", 1)[0]
    for path in sorted((README.parent / "results").glob("*.json")):
        data = json.loads(path.read_text())
        after_title = section.split(f"### {data['title']}\n", 1)[1]
        own = after_title.split("\n### ", 1)[0]  # this table's part of the section
        assert data["notes"] in own, f"{path.name}: notes missing beside its README table"
        assert provenance_line(data) in own


def python_blocks_with_output() -> list[tuple[str, str | None]]:
    """Each python block and the ```text block right after it (what it prints), if any."""
    pairs = re.findall(r"```python\n(.*?)```\n(?:\n```text\n(.*?)```\n)?", TEXT, flags=re.S)
    return [(code, out or None) for code, out in pairs]


def test_readme_python_blocks_that_print_say_what() -> None:
    pairs = python_blocks_with_output()
    assert len(pairs) == len(blocks("python"))
    for i, (code, out) in enumerate(pairs):
        assert ("print(" in code) == (out is not None), f"python block {i}: print without output"


@pytest.mark.parametrize("index", range(len(blocks("python"))))
def test_readme_python_block_prints_what_it_says(
    index: int, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, expected = python_blocks_with_output()[index]
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        capsys.readouterr()
        exec(compile(code, f"README.md python block {index}", "exec"), {})
        logs = re.compile(r"^.*\[torchrl\]\[[A-Z]+\].*\n", flags=re.M)  # TorchRL logs to stdout
        printed = logs.sub("", capsys.readouterr().out)
    finally:
        os.chdir(cwd)
    if expected is not None:
        assert printed == expected, f"README python block {index} printed:\n{printed}"
