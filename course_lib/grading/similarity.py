"""The similarity report: graded functions that are near-copies, for a person to judge.

``course autograde`` writes ``similarity.csv`` beside ``grades.csv``: each graded function of each
submission is compared with the library's implementations that the lab declares off limits for it
(a pasted copy of the library's source) and with the same function of every other submission (two
students sharing code). Nothing here changes a grade: a copy that computes the right thing keeps
its points, and a person decides.

Functions are compared as token sequences with comments, docstrings and formatting removed and
every local name replaced by a placeholder, so renaming variables does not hide a copy. Short
functions (fewer than ``MIN_TOKENS`` tokens), where honest answers converge on the same line, are
left out.
"""

from __future__ import annotations

import ast
import builtins
import difflib
import inspect
import io
import keyword
import textwrap
import token
import tokenize
from dataclasses import dataclass
from pathlib import Path

import nbformat

from course_lib.grading.spreadsheet import write_csv

THRESHOLD = 0.9  # similarity ratio from which a pair is listed
MIN_TOKENS = 40

_KEEP = set(dir(builtins)) | {"np", "numpy", "torch", "gym", "math"}


MAX_TOKENS = 2000  # tokens of a function that are compared (lab functions have a few hundred)


def normalized_tokens(source: str) -> list[str]:
    """The tokens of ``source`` without comments or docstrings, local names replaced by ``_``.

    Read by the tokenizer alone, in one pass (no syntax tree, whose recursion an 800-term sum
    exhausts), and cut at :data:`MAX_TOKENS`: whatever a submission holds, this takes linear
    time and never raises.
    """
    tokens: list[str] = []
    block_start = True  # after a ``:`` line and its INDENT a lone string is a docstring
    try:
        for tok in tokenize.generate_tokens(io.StringIO(textwrap.dedent(source)).readline):
            if tok.type in (token.COMMENT, token.NL, token.ENDMARKER):
                continue
            if tok.type in (token.NEWLINE, token.INDENT, token.DEDENT):
                block_start = tok.type == token.INDENT or (
                    block_start and tok.type != token.NEWLINE
                )
                continue
            if tok.type == token.STRING and block_start:
                continue  # a docstring (its NEWLINE follows and ends the block's start)
            block_start = False
            if tok.type == token.NAME and not keyword.iskeyword(tok.string):
                tokens.append(tok.string if tok.string in _KEEP else "_")
            else:
                tokens.append(tok.string)
            if len(tokens) >= MAX_TOKENS:
                break
    except (tokenize.TokenError, SyntaxError, ValueError):
        return []
    return tokens


def ratio(a: list[str], b: list[str]) -> float:
    """Similarity of two token sequences in [0, 1] (difflib's ratio)."""
    if not a or not b:
        return 0.0
    return difflib.SequenceMatcher(None, a, b, autojunk=False).ratio()


def function_sources(notebook: Path, names: set[str]) -> dict[str, str]:
    """Source of each top-level ``def NAME`` among ``names`` in the notebook's code cells."""
    try:
        nb = nbformat.read(notebook, as_version=4)
    except Exception:
        return {}
    found = {}
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        try:
            tree = ast.parse(cell.source)
        except SyntaxError:
            continue
        for node in tree.body:
            if isinstance(node, ast.FunctionDef) and node.name in names:
                found[node.name] = ast.get_source_segment(cell.source, node) or ""
    return found


def library_sources(off_limits) -> dict[str, str]:
    """``{dotted name: source}`` of the library functions a lab declares off limits."""
    from course_lib.grading.ownwork import resolve

    sources = {}
    for entry in off_limits:
        if not isinstance(entry, str):
            continue
        try:
            obj = resolve(entry)
            sources[entry] = inspect.getsource(getattr(obj, "py_func", obj))
        except (ImportError, AttributeError, OSError, TypeError):
            continue
    return sources


@dataclass
class Pair:
    function: str
    student: str
    other: str  # another student, or "library: dotted.name"
    score: float


def compare(functions: dict[str, dict[str, str]], library: dict[str, dict[str, str]]) -> list[Pair]:
    """Pairs above :data:`THRESHOLD`.

    Args:
        functions: ``{function: {student: source}}``.
        library: ``{function: {dotted name: source}}`` of its off-limits implementations.
    """
    pairs = []
    for function, by_student in functions.items():
        tokens = {s: normalized_tokens(src) for s, src in by_student.items()}
        tokens = {s: t for s, t in tokens.items() if len(t) >= MIN_TOKENS}
        refs = {n: normalized_tokens(src) for n, src in library.get(function, {}).items()}
        for student, toks in sorted(tokens.items()):
            for name, ref in refs.items():
                score = ratio(toks, ref)
                if score >= THRESHOLD:
                    pairs.append(Pair(function, student, f"library: {name}", score))
        students = sorted(tokens)
        for i, a in enumerate(students):
            for b in students[i + 1 :]:
                score = ratio(tokens[a], tokens[b])
                if score >= THRESHOLD:
                    pairs.append(Pair(function, a, b, score))
    return sorted(pairs, key=lambda p: (-p.score, p.function, p.student))


def similarity_report(lab: str, submissions, root: Path, out: Path) -> list[Pair]:
    """Write ``out`` (CSV: function, student, other, score) for the submissions of ``lab``."""
    from course_lib.grading.pipeline import instructor_graders

    graders = instructor_graders(lab, root)
    names = {g.name for g in graders.values()}
    functions: dict[str, dict[str, str]] = {name: {} for name in names}
    for sub in submissions:
        if sub.path is None:
            continue
        for name, source in function_sources(sub.path, names).items():
            functions[name][sub.student] = source
    library = {g.name: library_sources(g.off_limits) for g in graders.values()}
    pairs = compare(functions, library)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_csv(
        out,
        ["function", "student", "other", "score"],
        ([p.function, p.student, p.other, f"{p.score:.3f}"] for p in pairs),
    )
    return pairs
