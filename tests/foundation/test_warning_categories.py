"""Every warning the library gives is a HeadmonWarning, so the CLI prints it as one
'Warning: ...' line (and -q silences it) instead of Python's file:line and source dump."""
from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_every_library_warning_names_a_headmon_category():
    bare = []
    for p in sorted([*(REPO / "pipeline").rglob("*.py"), *(REPO / "cli").rglob("*.py")]):
        for n in ast.walk(ast.parse(p.read_text(), str(p))):
            if (isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute) and n.func.attr == "warn"
                    and getattr(n.func.value, "id", None) == "warnings"):
                cat = n.args[1] if len(n.args) > 1 else next((k.value for k in n.keywords if k.arg == "category"), None)
                if cat is None or "Headmon" not in ast.unparse(cat):
                    bare.append(f"{p.relative_to(REPO)}:{n.lineno}")
    assert bare == [], "warnings.warn without a HeadmonWarning category: " + ", ".join(bare)

