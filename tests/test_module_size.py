"""No module under ``blend_rl/`` is longer than :data:`MAX_LINES` lines unless its docstring says why.

A module that is one cohesive piece (one algorithm a reader needs in one place) may stay longer: its module
docstring then carries a line starting with :data:`MARKER` ("Long because: ...") giving the reason. Anything
else is split along its jobs (ARCHITECTURE.md's module map names the parts).
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "blend_rl"
MAX_LINES = 600
MARKER = "Long because:"


def long_modules(root: Path = PACKAGE, max_lines: int = MAX_LINES) -> list[str]:
    """``"<path>: <n> lines"`` for every module over ``max_lines`` lines whose docstring has no :data:`MARKER` line
    with a reason after it."""
    out = []
    for path in sorted(root.rglob("*.py")):
        text = path.read_text()
        n = len(text.splitlines())
        if n <= max_lines:
            continue
        doc = ast.get_docstring(ast.parse(text, str(path))) or ""
        reasons = [line.strip()[len(MARKER) :].strip() for line in doc.splitlines() if line.strip().startswith(MARKER)]
        if not any(reasons):
            out.append(f"{path.relative_to(root.parent)}: {n} lines")
    return out


def test_no_module_over_the_limit_without_a_reason():
    long = long_modules()
    assert not long, (
        f"modules over {MAX_LINES} lines: {long}; split each along its jobs (and update ARCHITECTURE.md's module "
        f"map), or, for one cohesive algorithm, say why in its module docstring on a line '{MARKER} <reason>'"
    )


def test_the_check_sees_a_long_module_and_its_reason(tmp_path):
    pkg = tmp_path / "blend_rl"
    pkg.mkdir()
    body = "x = 1\n" * 20
    (pkg / "short.py").write_text('"""Short."""\n' + "x = 1\n" * 9)
    (pkg / "long.py").write_text('"""Long, no reason."""\n' + body)
    (pkg / "empty_reason.py").write_text(f'"""Long.\n\n{MARKER}\n"""\n' + body)
    (pkg / "reasoned.py").write_text(f'"""Long.\n\n{MARKER} one algorithm, read top to bottom.\n"""\n' + body)
    (pkg / "comment_only.py").write_text(f"# {MARKER} a comment is not the docstring\n" + body)
    assert long_modules(pkg, max_lines=10) == [
        "blend_rl/comment_only.py: 21 lines",
        "blend_rl/empty_reason.py: 24 lines",
        "blend_rl/long.py: 21 lines",
    ]
