"""The rooms of course_lib import each other in one direction only (CONTRIBUTING.md)."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "course_lib"

ALLOWED = {
    "envs": {"viz"},  # envs render their frames with viz; viz loads PyBullet quietly via envs
    "viz": {"envs"},
    "dp": {"envs", "viz"},
    "rl": {"envs", "viz"},
    "oc": {"envs", "viz"},
    "smoothing": {"envs", "viz", "oc"},
    "robots": {"envs", "viz", "rl"},
    "compare": {"envs", "viz", "rl", "oc", "smoothing"},
    "site": set(),  # the website and offline maths: nbformat, Sphinx, MathJax only
    "grading": {"envs", "viz", "dp", "rl", "oc", "smoothing", "robots", "compare", "site"},
    "cli": {"envs", "viz", "dp", "rl", "oc", "smoothing", "robots", "compare", "grading", "site"},
}
# Modules at the bottom, beside the rooms: any room may import them, they import no course_lib.
BOTTOM = {"executor", "journal", "claims"}


def imported_rooms(path: Path) -> set[str]:
    rooms = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = []
        if isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        for name in names:
            parts = name.split(".")
            if parts[0] == "course_lib" and len(parts) > 1 and parts[1] not in BOTTOM:
                rooms.add(parts[1])
    return rooms


def test_every_room_is_known():
    rooms = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    assert rooms == set(ALLOWED), rooms ^ set(ALLOWED)


def test_imports_point_one_way():
    wrong = []
    for room, allowed in ALLOWED.items():
        for path in (PACKAGE / room).rglob("*.py"):
            for other in imported_rooms(path) - allowed - {room}:
                wrong.append(f"{path.relative_to(PACKAGE)} imports course_lib.{other}")
    assert not wrong, wrong


def test_bottom_modules_import_no_course_lib():
    for name in BOTTOM:
        tree = ast.parse((PACKAGE / f"{name}.py").read_text())
        for node in ast.walk(tree):
            modules = []
            if isinstance(node, ast.ImportFrom):
                modules = [node.module or ""] if node.level == 0 else ["course_lib (relative)"]
            elif isinstance(node, ast.Import):
                modules = [alias.name for alias in node.names]
            wrong = [m for m in modules if m.split(".")[0] == "course_lib" or "relative" in m]
            assert not wrong, f"course_lib/{name}.py imports {wrong}"
