"""The equation index (docs/equations.md) and CONTRIBUTING.md point at code that exists.

References are written `path::Name` or `path::Class.member` (a pytest node id's form) or `path` alone, in
backticks. Every path must be a file of the repository; every name must be defined in that file: for Python,
found by `ast` (a module-level def, class or assignment; a member of a class body, one dot per level); for
TypeScript, a `const|let|function|class|type|interface` declaration. The seed tables of the index must list
every numbered equation (seed 000: 1-37, seed 001: 1-33) once, with a known status, and a `code` row must
name where. A failure here means code moved or was renamed: update the docs in the same commit.
"""

from __future__ import annotations

import ast
import re
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
INDEX = ROOT / "docs" / "equations.md"
DOCS = (INDEX, ROOT / "CONTRIBUTING.md")

REF = re.compile(
    r"`([A-Za-z0-9_][A-Za-z0-9_./-]*\.(?:py|md|tsx?|toml|ini|xml|sh|json))(?:::([A-Za-z_][\w.]*))?`"
)
STATUSES = {"code", "physics", "derivation", "proof", "missing", "not used"}
SEED_EQUATIONS = {"000": 37, "001": 33}


def references(doc: Path) -> list[tuple[str, str | None]]:
    return [(m.group(1), m.group(2)) for m in REF.finditer(doc.read_text(encoding="utf-8"))]


@cache
def _python_names(path: Path) -> dict:
    """name -> nested dict of the names defined in its body (classes), {} for functions and assignments."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))

    def scan(body) -> dict:
        found: dict = {}
        for node in body:
            if isinstance(node, ast.ClassDef):
                found[node.name] = scan(node.body)
            elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                found.setdefault(node.name, {})
            elif isinstance(node, ast.Assign):
                for target in node.targets:
                    for n in ast.walk(target):
                        if isinstance(n, ast.Name):
                            found.setdefault(n.id, {})
            elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                found.setdefault(node.target.id, {})
            elif isinstance(node, (ast.If, ast.Try)):  # definitions under `if`/`try` at module level
                for part in (node.body, getattr(node, "orelse", []), getattr(node, "finalbody", [])):
                    for k, v in scan(part).items():
                        found.setdefault(k, v)
                for handler in getattr(node, "handlers", []):
                    for k, v in scan(handler.body).items():
                        found.setdefault(k, v)
        return found

    return scan(tree.body)


def defined(path: Path, name: str) -> bool:
    if path.suffix == ".py":
        scope = _python_names(path)
        for part in name.split("."):
            if part not in scope:
                return False
            scope = scope[part]
        return True
    if path.suffix in (".ts", ".tsx") and "." not in name:
        decl = rf"\b(?:const|let|var|function|class|type|interface)\s+{re.escape(name)}\b"
        return re.search(decl, path.read_text(encoding="utf-8")) is not None
    return False


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_reference_exists(doc):
    assert doc.exists(), f"{doc.relative_to(ROOT)} is missing"
    refs = references(doc)
    assert refs, f"no references found in {doc.name}"
    bad = []
    for path, name in refs:
        target = ROOT / path
        if not target.is_file():
            bad.append(f"{path}: no such file")
        elif name is not None and not defined(target, name):
            bad.append(f"{path}::{name}: not defined there")
    assert not bad, f"{doc.name} points at code that is gone (update the doc):\n" + "\n".join(
        sorted(set(bad))
    )


def _cells(line: str) -> list[str]:
    return [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]


def seed_rows() -> dict[str, list[list[str]]]:
    """Seed number -> the rows of its equation table (the section headed '## Seed NNN')."""
    rows: dict[str, list[list[str]]] = {}
    seed = None
    for line in INDEX.read_text(encoding="utf-8").splitlines():
        head = re.match(r"## Seed (\d{3})\b", line)
        if head:
            seed = head.group(1)
            rows[seed] = []
        elif line.startswith("## "):
            seed = None
        elif seed and re.match(r"\| eq\. \d", line):
            rows[seed].append(_cells(line))
    return rows


def test_index_lists_every_seed_equation_once_with_a_status():
    rows = seed_rows()
    assert set(rows) == set(SEED_EQUATIONS)
    for seed, n in SEED_EQUATIONS.items():
        numbers = []
        for cells in rows[seed]:
            assert len(cells) == 6, f"seed {seed} row {cells[:1]} has {len(cells)} columns, not 6"
            m = re.fullmatch(r"eq\. (\d+)", cells[0])
            assert m, f"seed {seed}: first column {cells[0]!r} is not 'eq. N'"
            numbers.append(int(m.group(1)))
            assert cells[1] in STATUSES, f"seed {seed} eq. {m.group(1)}: unknown status {cells[1]!r}"
            if cells[1] == "code":
                assert "::" in cells[3], f"seed {seed} eq. {m.group(1)} is 'code' but names no function"
            if cells[1] != "code" and cells[1] != "physics":
                assert cells[2] and (cells[5] or cells[1] in ("derivation", "proof")), (
                    f"seed {seed} eq. {m.group(1)}: say what it computes and why it is not implemented"
                )
        assert numbers == list(range(1, n + 1)), f"seed {seed}: equations {numbers} are not 1..{n} in order"


def test_the_count_line_agrees_with_the_tables():
    counts = {s: 0 for s in STATUSES}
    for cells_list in seed_rows().values():
        for cells in cells_list:
            counts[cells[1]] += 1
    text = " ".join(INDEX.read_text(encoding="utf-8").split())
    total = sum(counts.values())
    assert f"Count: {total} numbered equations" in text
    for status, k in counts.items():
        assert re.search(rf"\b{k} (?:are )?`{status}`", text), f"the count line should say {k} `{status}`"
    assert f"{total - counts['code']} are not evaluated by ExoRehab's own code" in text
