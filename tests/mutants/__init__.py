"""Plausible wrong implementations of every graded function, one module per lab.

``tests/mutants/labNN_name.py`` defines ``MUTANTS = {"grade_x": [wrong_fn, ...]}`` for the graders
of ``course_lib/grading/labNN_name.py``; ``tests/test_graders.py`` requires every one to be rejected.

A graded function that the lab gives (a locked cell, such as ``train_reinforce``) is wrong only
through what the student wrote around it: :func:`notebook_function` builds it as a notebook would,
the solution's code cells run in one namespace with some answers replaced and cells added.
"""

from __future__ import annotations

import contextlib
import io
import textwrap

import nbformat

from course_lib.grading.pipeline import course_root


def notebook_function(
    lab: str,
    function: str,
    name: str,
    doc: str,
    *,
    answers: dict[str, str] | None = None,
    added: str = "",
):
    """``function`` as the lab's notebook defines it, with the student's answers and added code.

    The solution notebook's setup and solution cells run in order in a fresh namespace (a
    solution cell's source replaced by ``answers[grade_id]`` where given), then ``added`` (a cell the
    student added, or wrote into a solution cell), then the cell that defines ``function`` (given,
    or the student's answer when ``answers`` holds one for it).
    Test cells and cells that try or run things are left out. The function is renamed ``name``
    (with docstring ``doc``) so that a failing test can say which mutant it is.
    """
    answers = answers or {}
    nb = nbformat.read(course_root() / "solutions" / lab / f"{lab}.ipynb", as_version=4)
    cells, given = [], None
    for cell in nb.cells:
        meta = cell.metadata.get("nbgrader", {})
        gid = meta.get("grade_id", "")
        if cell.cell_type != "code" or meta.get("grade") or gid.startswith("try") or gid == "run":
            continue
        if gid == function:  # the given cell (or the student's loop: its answer replaces it)
            given = textwrap.dedent(answers.pop(gid, cell.source))
        elif meta.get("solution"):
            cells.append(textwrap.dedent(answers.pop(gid, cell.source)))
        else:
            cells.append(cell.source)
    if given is None or answers:
        raise ValueError(f"{lab}: no given cell {function!r}, or unknown answers {sorted(answers)}")
    namespace: dict = {"__name__": f"notebook_{name}"}
    with contextlib.redirect_stdout(io.StringIO()):  # the given cells print their settings
        for source in (*cells, textwrap.dedent(added), given):
            exec(compile(source, f"<{lab} {name}>", "exec"), namespace)
    fn = namespace[function]
    fn.__name__ = fn.__qualname__ = name
    fn.__doc__ = doc
    return fn


def training_route_mutants(lab: str, function: str, hand_written: str):
    """A maker of ``function`` mutants for ``lab``: ``make(name, doc, *, answers=None, body="")``.

    With ``body``, the student's added cell holds ``hand_written`` (correct pieces of their own,
    ending in ``_train = train``) and rebinds ``train``, the name the given cell calls, to
    ``def train(config, **pieces): <body>``.
    """

    def make(name: str, doc: str, *, answers: dict[str, str] | None = None, body: str = ""):
        added = ""
        if body:
            rebound = textwrap.indent(textwrap.dedent(body), "    ")
            added = f"{hand_written}\n\ndef train(config, **pieces):\n{rebound}"
        return notebook_function(lab, function, name, doc, answers=answers, added=added)

    return make
