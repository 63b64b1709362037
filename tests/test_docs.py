"""Every Python snippet of README.md and docs/*.md runs, as a user would paste them.

One test per markdown file: its fenced ``python`` blocks run in order in one fresh
namespace (a later block may use the names of an earlier one), in a temporary working
directory (files the snippets write land there), with ``MUJOCO_GL=egl``. Tracebacks point
at the markdown file's own lines.

Conventions in the markdown:

* ```` ```python ```` blocks run; ```` ```bash ```` (shell commands) and other languages do not.
* ```` ```python no-run ```` opts a block out; only for a snippet that cannot run here, with
  the reason in the text next to it.
* ```` ```text output ```` right after a python block (blank lines between are allowed) is
  what that block prints: the test compares it line by line with the block's stdout.
"""

from __future__ import annotations

import contextlib
import io
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

from pps_bt.sim import World

ROOT = Path(__file__).resolve().parents[1]
GUIDES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(?P<lang>[\w+-]*)(?P<markers>[^`]*)$")


@dataclass(frozen=True)
class Block:
    """One fenced block: its language, the markers after it, its source and position."""

    lang: str
    markers: frozenset[str]
    source: str
    line: int  # 1-based line of the first source line in the markdown file
    follows_block: bool  # only blank lines separate it from the previous block's fence


def fenced_blocks(text: str) -> list[Block]:
    """The fenced blocks of a markdown text, in order."""
    blocks: list[Block] = []
    lines = text.splitlines()
    i, last_close = 0, -2
    while i < len(lines):
        match = FENCE.match(lines[i])
        if match is None:
            i += 1
            continue
        start = i + 1
        end = start
        while end < len(lines) and lines[end].rstrip() != "```":
            end += 1
        if end == len(lines):
            raise AssertionError(f"unclosed fence at line {i + 1}")
        gap = lines[last_close + 1:i] if last_close >= 0 else ["x"]
        blocks.append(Block(
            lang=match["lang"], markers=frozenset(match["markers"].split()),
            source="\n".join(lines[start:end]) + "\n", line=start + 1,
            follows_block=all(not g.strip() for g in gap)))
        last_close = end
        i = end + 1
    return blocks


def _collect_worlds(namespace: dict[str, object], worlds: dict[int, World]) -> None:
    """Adds the namespace's worlds to ``worlds``, to close them once the file has run."""
    for value in namespace.values():
        if isinstance(value, World):
            worlds[id(value)] = value


def _run(path: Path, blocks: list[Block]) -> int:
    """Runs the python blocks of ``path`` in one namespace; returns how many ran."""
    name = str(path.relative_to(ROOT))
    namespace: dict[str, object] = {"__name__": "__main__"}
    worlds: dict[int, World] = {}
    ran, stdout = 0, None
    try:
        for block in blocks:
            if block.lang == "text" and "output" in block.markers:
                assert stdout is not None and block.follows_block, (
                    f"{name}:{block.line}: an output block must follow a python block")
                assert stdout.splitlines() == block.source.splitlines(), (
                    f"{name}: python block {ran} printed\n{stdout}\n"
                    f"where the guide shows (line {block.line})\n{block.source}")
            stdout = None
            if block.lang != "python" or "no-run" in block.markers:
                continue
            ran += 1
            code = compile("\n" * (block.line - 1) + block.source, name, "exec")
            buffer = io.StringIO()
            try:
                with contextlib.redirect_stdout(buffer):
                    exec(code, namespace)
            except Exception as error:
                raise AssertionError(
                    f"{name}: python block {ran} (line {block.line}) raised "
                    f"{type(error).__name__}: {error}") from error
            finally:
                _collect_worlds(namespace, worlds)
            stdout = buffer.getvalue()
            print(stdout, end="")
    finally:
        for world in worlds.values():
            world.close()
    return ran


@pytest.mark.parametrize("path", GUIDES, ids=[p.name for p in GUIDES])
def test_the_guide_snippets_run(
        path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MUJOCO_GL", "egl")
    blocks = fenced_blocks(path.read_text())
    for block in blocks:
        if block.lang == "python":
            assert block.markers <= {"no-run"}, (
                f"{path.name}:{block.line}: unknown marker(s) {sorted(block.markers)}")
    _run(path, blocks)


def test_fenced_blocks_reads_languages_markers_and_lines() -> None:
    text = "x\n```python\na = 1\n```\n\n```text output\n1\n```\n```python no-run\nb\n```\n"
    blocks = fenced_blocks(text)
    assert [(b.lang, sorted(b.markers), b.line, b.follows_block) for b in blocks] == [
        ("python", [], 3, False), ("text", ["output"], 7, True),
        ("python", ["no-run"], 10, True)]
    assert blocks[0].source == "a = 1\n"
