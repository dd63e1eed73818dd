import doctest
import re
from pathlib import Path

import cmpm

ROOT = Path(__file__).resolve().parents[2]


def test_package_docstring_runs():
    result = doctest.testmod(cmpm, verbose=False)
    assert result.attempted > 0 and result.failed == 0


def test_readme_quick_start_is_two_commands_and_ci_runs_the_test_one():
    text = (ROOT / "README.md").read_text()
    quick = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```bash\n(.*?)\n```", quick, re.S)
    assert len(blocks) == 2 and all("\n" not in b for b in blocks)
    assert "cmpm reproduce" in blocks[0] and "pytest" in blocks[1]
    marker = text.split("<!-- test-command -->", 1)[1]
    assert re.search(r"```bash\n(.*?)\n```", marker, re.S).group(1) == blocks[1]
    assert "test-command" in (ROOT / ".ci" / "run").read_text()


def test_readme_python_example_runs():
    result = doctest.testfile(str(ROOT / "README.md"), module_relative=False)
    assert result.attempted >= 10 and result.failed == 0
