"""README's console examples are what the program prints.

Every ``$ python -m hansen_core …`` line of a ```console block of README.md is run (in one
temporary folder, in order, so that a file one example writes is there for the next), and
each output line README shows under it must appear in the program's output, in order. A
"…" or "..." in a README line stands for any text; numbers must agree to the digits shown
(1e-9 relative, to allow for the last digit's rounding). Commands that show no output are
run only when they write a file (``--out``) that a later example reads; ``study`` commands
without shown output are left out (they take long and print tables README quotes elsewhere).
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import unicodedata
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
README = REPO / "README.md"
NUMBER = re.compile(r"^[-+−]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?%?$")
WILDCARD = re.compile(r"…|\.\.\.")


@dataclass
class Example:
    command: str
    expected: list[str]
    line: int


def examples(text: str) -> list[Example]:
    """The console examples of README, in order."""
    out: list[Example] = []
    in_block, current = False, None
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.strip().startswith("```"):
            in_block = line.strip() == "```console"
            current = None
            i += 1
            continue
        if in_block:
            if line.startswith("$ "):
                command, start = line[2:], i + 1
                while command.rstrip().endswith("\\"):
                    i += 1
                    command = command.rstrip()[:-1] + " " + lines[i].strip()
                command = re.sub(r"\s+#.*$", "", command).strip()
                current = Example(command, [], start)
                out.append(current)
            elif current is not None and line.strip():
                current.expected.append(line.rstrip())
        i += 1
    return out


def _tokens(line: str) -> list[str]:
    return line.split()


def _same(expected: str, actual: str) -> bool:
    """Whether ``actual`` is ``expected`` up to wildcards and the digits shown.

    Both are compared in Unicode NFC: "â" typed precomposed in README and printed as
    "a" + combining circumflex by the program look the same and are the same text.
    """
    expected, actual = unicodedata.normalize("NFC", expected), unicodedata.normalize("NFC", actual)
    if WILDCARD.search(expected):
        parts = [re.escape(p) for p in WILDCARD.split(expected)]
        return re.fullmatch(".*".join(parts), actual.strip()) is not None or \
            re.search(".*".join(parts).strip(), actual) is not None
    e, a = _tokens(expected), _tokens(actual)
    if len(e) != len(a):
        return False
    for x, y in zip(e, a):
        if x == y:
            continue
        if NUMBER.match(x) and NUMBER.match(y):
            fx, fy = float(x.rstrip("%").replace("−", "-")), float(y.rstrip("%").replace("−", "-"))
            if abs(fx - fy) <= 1e-9 * max(abs(fx), abs(fy)):
                continue
        return False
    return True


def _run(example: Example, cwd: Path) -> subprocess.CompletedProcess:
    argv = shlex.split(example.command)
    assert argv[:3] == ["python", "-m", "hansen_core"], example.command
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, *argv[1:]], cwd=cwd, capture_output=True, text=True,
                          timeout=600, env=env)


EXAMPLES = examples(README.read_text(encoding="utf-8"))


def test_readme_has_console_examples():
    assert len(EXAMPLES) >= 10 and sum(bool(e.expected) for e in EXAMPLES) >= 6


def test_readme_console_examples_print_what_readme_says(tmp_path):
    needed = {tok for e in EXAMPLES for tok in shlex.split(e.command) if tok.endswith(".csv")}
    problems = []
    for example in EXAMPLES:
        argv = shlex.split(example.command)
        writes = "--out" in argv and argv[argv.index("--out") + 1] in needed
        if not example.expected and not writes:
            continue
        if argv[3] == "study" and not example.expected:
            continue
        proc = _run(example, tmp_path)
        actual = (proc.stdout + proc.stderr).splitlines()
        k = 0
        for want in example.expected:
            while k < len(actual) and not _same(want, actual[k]):
                k += 1
            if k == len(actual):
                problems.append(f"README line {example.line}: `{example.command}`\n  expected: {want}\n  "
                                f"program printed:\n    " + "\n    ".join(actual[:40]))
                break
            k += 1
    assert not problems, "\n\n".join(problems)


@pytest.mark.parametrize("expected, actual, same", [
    ("V_N = 9.44856e-35   (x)", "V_N = 9.44856e-35   (x)", True),
    ("     a     0.2     0.0018", "     a     0.2     0.0019", False),
    ("fit: β 95.3 %, y …", "fit: β 95.3 %, y (re-simulated) 93.9 %", True),
    ("converged: a", "stalled: a", False),
], ids=["equal", "a digit off", "wildcard", "another status"])
def test_the_comparison_can_fail(expected, actual, same):
    assert _same(expected, actual) is same
