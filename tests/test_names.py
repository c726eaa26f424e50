"""One rule for ORM class names: every mapped class ends in ``Row``.

``Episode`` is the learning core's episode (``models.episode``); the table's
row is ``EpisodeRow``. A table class without the suffix, or a value type that
takes a table's name, fails here.
"""

from __future__ import annotations

import ast
from pathlib import Path

from backend.db import Base

ROOT = Path(__file__).resolve().parents[1]


def test_every_mapped_class_ends_in_row() -> None:
    names = sorted(m.class_.__name__ for m in Base.registry.mappers)
    assert names, "no mapped classes found"
    assert [n for n in names if not n.endswith("Row")] == []


def test_no_class_elsewhere_takes_a_table_class_name() -> None:
    tables = {m.class_.__name__ for m in Base.registry.mappers}
    clashes = []
    for path in [*ROOT.joinpath("backend").rglob("*.py"), *ROOT.joinpath("models").rglob("*.py")]:
        if path == ROOT / "backend" / "db.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ClassDef) and node.name in tables:
                clashes.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name}")
    assert clashes == []
