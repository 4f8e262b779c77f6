"""Every measured outcome a lecture's text reports is a checked claim (issue 24), statically.

A sentence of a lecture's markdown that reports a measured outcome carries a tag ``[claim: ID]``,
and a code cell of the same notebook calls ``claim("ID", ...)`` or ``claim_over_seeds("ID", ...)``
(:mod:`course_lib.claims`), which prints the verdict next to the output it reads and raises when
the outcome no longer holds; executing the lectures (``tests/test_notebooks.py``) then fails on a
broken claim. This module checks, without a kernel, that the tags and the calls match.

**Which sentences report a measured outcome** (:func:`reports_outcome`, a narrow heuristic with its
own tests below). A sentence is flagged when it contains

- an *outcome word*: a verb in the present tense saying what a run does, or a comparison of
  results (:data:`OUTCOME_WORDS`: beats, fails, falls, learns, reaches, stays, grows, shrinks,
  never, faster, slower, more than, fewer than, far below, a tenth, within, ...), or
- a *ratio or a share*: ``8.6x``, ``3 times``, ``87%`` (:data:`RATIO`), which are the results of
  a measurement, not settings.

**Constants and definitions are not outcomes.** A number with a unit alone ("the control period
is 5 ms", "16 envs x 50 steps", "a 5 cm kernel") says what the lecture sets up or defines, and is
not flagged. Nor is the past tense or an infinitive ("a model learned from a demonstration", "the
episode reached a terminal state", "what a policy has to beat"): the lectures report their own
results in the present, and the past tells history or defines terms. What the text says the set-up *did* is: "the pendulum never reaches upright",
"PPO needs 8.6x the steps". When a flagged sentence states a property of the model or a setting
("gravity's torque reaches 15 rad/s²"), it is a claim too, checked cheaply against the code.

**Known limits** (narrow on purpose, so that what it flags is worth a check): plural verbs
("the variants reach"), comparatives without "than" ("far lower") and outcomes stated without any
listed word are not flagged; a reviewer still reads for them, and a lecture may tag and check such a
sentence anyway.

Not read: headings, code (fenced or inline, replaced by ``CODE``), mathematics (``$...$``,
replaced by ``MATH``) and the "Further reading" section (citations, not outcomes).

Lectures not yet converted are listed in :data:`PENDING` (issue 24), so that the gap is visible;
the heuristic's tests and the tag-call matching run on the others.
"""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

import pytest

from course_lib.claims import CLAIM_ID

ROOT = Path(__file__).resolve().parents[1]
LECTURES = sorted((ROOT / "lectures").glob("*.ipynb"))

# Not yet converted, issue 24: their measured sentences carry no claim tags yet. Remove a lecture
# from this tuple when each of its measured sentences is tagged and checked (lectures 05 and 06
# are another developer's; 07's training claims rest on one seed and a 12-minute budget).
PENDING = (
    "01b_environments",
    "04_vanilla_policy_gradient",
    "05_ppo",
    "06_rl_for_robots",
    "07_sim_to_real",
    "08_trajectory_optimization",
)

#: Words and phrases that report what a run did or how two results compare (whole words).
OUTCOME_WORDS = (
    "beats", "outperforms", "fails", "falls", "learns", "reaches", "solves", "converges",
    "improves", "stays", "drops", "grows", "shrinks", "explodes", "never",
    "faster", "slower", "more than", "fewer than", "less than", "better than", "worse than",
    "higher than", "lower than", "larger than", "smaller than",
    "times fewer", "times more", "times larger", "times smaller",
    "far below", "far above", "well under", "as good as", "a tenth", "a fraction of", "within",
)  # fmt: skip
_WORDS = re.compile(r"\b(?:" + "|".join(re.escape(w) for w in OUTCOME_WORDS) + r")\b", re.I)
#: A ratio (``8.6x``, ``10 times``, not ``64x64`` nor ``11 x 11``) or a share (``87%``).
RATIO = re.compile(
    r"\b\d+(?:\.\d+)?\s?(?:[x×](?![\w\s]*\d)|times\b)|\d(?:\.\d+)?\s?%|\bpercent\b", re.I
)
TAG = re.compile(r"\[claim:\s*([^\]]*)\]")


def cells(path: Path) -> list[dict]:
    return json.loads(path.read_text())["cells"]


def source(cell: dict) -> str:
    return "".join(cell["source"])


def _plain(text: str) -> str:
    """Markdown without code, mathematics, links' targets, emphasis and headings."""
    text = re.sub(r"```.*?```", " CODE ", text, flags=re.S)
    text = re.sub(r"\$\$.*?\$\$", " MATH. ", text, flags=re.S)
    text = re.sub(r"\$[^$]*\$", "MATH", text)
    text = re.sub(r"`[^`]*`", "CODE", text)
    text = re.sub(r"\]\([^)]*\)", "]", text)
    text = re.sub(r"[*_]{1,2}(?=\w)|(?<=\w)[*_]{1,2}", "", text)
    return "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("#"))


def sentences(markdown: str) -> list[str]:
    """The sentences of a markdown cell: paragraphs, list items and table rows, split at
    sentence ends (a claim tag after the full stop stays with its sentence)."""
    blocks, current = [], []
    for line in _plain(markdown).splitlines():
        stripped = line.strip()
        starts_item = re.match(r"^([-*]|\d+\.)\s", stripped) or stripped.startswith("|")
        if not stripped or starts_item:
            if current:
                blocks.append(" ".join(current))
            current = [] if not stripped else [stripped]
            if stripped.startswith("|"):
                blocks.append(stripped)
                current = []
            continue
        current.append(stripped)
    if current:
        blocks.append(" ".join(current))
    out = []
    for block in blocks:
        block = re.sub(r"([.!?])\s+(\[claim:[^\]]*\])", r"\1\2", block)  # tag after the stop
        for part in re.split(r"(?<=[.!?\]])\s+(?=[A-Z(\"'])", block):
            part = part.strip()
            if part and not re.fullmatch(r"[-|:\s]*", part):
                out.append(part)
    return out


def reports_outcome(sentence: str) -> bool:
    """Whether a sentence reports a measured outcome (the module docstring's rule)."""
    text = TAG.sub("", sentence)
    return bool(_WORDS.search(text) or RATIO.search(text))


def tags(sentence: str) -> list[str]:
    return [i.strip() for m in TAG.finditer(sentence) for i in m.group(1).split(",")]


def measured_sentences(path: Path):
    """``(cell index, sentence)`` of each sentence to check, before "Further reading"."""
    for i, cell in enumerate(cells(path)):
        if cell["cell_type"] != "markdown":
            continue
        text = source(cell)
        if "## Further reading" in text:
            text = text.split("## Further reading", 1)[0]
            yield from ((i, s) for s in sentences(text))
            return
        yield from ((i, s) for s in sentences(text))


def claim_calls(path: Path) -> list[tuple[int, str | None, int]]:
    """``(cell index, ID or None if not a literal, line)`` of each claim call in the code cells."""
    calls = []
    for i, cell in enumerate(cells(path)):
        if cell["cell_type"] != "code":
            continue
        code = "\n".join(
            line for line in source(cell).splitlines() if not line.lstrip().startswith(("%", "!"))
        )
        for node in ast.walk(ast.parse(code)):
            name = getattr(node, "func", None)
            name = getattr(name, "id", None) or getattr(name, "attr", None)
            if isinstance(node, ast.Call) and name in ("claim", "claim_over_seeds"):
                first = node.args[0] if node.args else None
                literal = isinstance(first, ast.Constant) and isinstance(first.value, str)
                calls.append((i, first.value if literal else None, node.lineno))
    return calls


def problems(path: Path) -> list[str]:
    """Every way the notebook's text and its claim calls disagree, one line each."""
    out = []
    calls = claim_calls(path)
    ids = [c for _, c, _ in calls if c is not None]
    for i, c, line in calls:
        if c is None:
            out.append(f"{path.name} cell {i} line {line}: claim ID is not a string literal")
        elif not CLAIM_ID.fullmatch(c):
            out.append(f"{path.name} cell {i}: malformed claim ID {c!r}")
    for c in sorted({c for c in ids if ids.count(c) > 1}):
        out.append(f"{path.name}: claim ID {c!r} is checked by {ids.count(c)} calls (one only)")
    for i, sentence in measured_sentences(path):
        found = tags(sentence)
        if reports_outcome(sentence) and not found:
            out.append(f"{path.name} cell {i}: untagged measured outcome: {sentence!r}")
        for c in found:
            if c not in ids:
                out.append(f"{path.name} cell {i}: [claim: {c}] has no claim({c!r}, ...) call")
    return out


CONVERTED = [p for p in LECTURES if p.stem not in PENDING]


def test_pending_names_real_lectures():
    names = {p.stem for p in LECTURES}
    assert set(PENDING) <= names, set(PENDING) - names
    assert CONVERTED, "no lecture is converted"


@pytest.mark.parametrize("path", CONVERTED, ids=lambda p: p.stem)
def test_every_measured_sentence_is_a_checked_claim(path):
    found = problems(path)
    assert not found, f"{len(found)} problem(s):\n" + "\n".join(found)


@pytest.mark.parametrize("path", LECTURES, ids=lambda p: p.stem)
def test_claim_ids_are_literal_and_unique(path):
    """Also in the pending lectures: a claim call there must already be well formed."""
    found = [p for p in problems(path) if "untagged" not in p]
    assert not found, "\n".join(found)


# The heuristic's own tests.


@pytest.mark.parametrize(
    "sentence",
    [
        "PPO needs 8.6x the simulator steps of first-order smoothing.",
        "With gamma = 0.8 the pendulum never reaches upright.",
        "The student without history fails on most episodes.",
        "87% of the episodes end up within 0.5 m.",
        "First-order smoothing is faster than PPO.",
        "SAC had fewer than a fifth of PPO's steps.",
        "The cart-pole falls after 12 steps.",
        "It costs about a tenth of the samples.",
    ],
)
def test_an_outcome_is_flagged(sentence):
    assert reports_outcome(sentence)


@pytest.mark.parametrize(
    "sentence",
    [
        "The control period is 5 ms.",  # a constant: the set-up, not an outcome
        "A 64x64 tanh MLP with a softmax over the two pushes.",
        "A grid of 11 × 11 × 17 × 17 states, 16 successors each.",
        "Each episode starts from a pitch up to 0.15 rad and lasts 10 s.",
        "The reward is 1 per step while the pole is up.",
        "Here is the loop of the slides, run for real on the course's cart-pole.",
    ],
)
def test_a_definition_is_not_flagged(sentence):
    assert not reports_outcome(sentence)


def test_sentences_split_paragraphs_items_tables_and_keep_tags():
    text = (
        "The pole stays up. [claim: up] Then a second one.\n"
        "- an item that falls\n- another, with `code 5x` and $3 x$\n\n| a | b |\n|---|---|\n"
        "## A heading that fails\nLast one."
    )
    found = sentences(text)
    assert found == [
        "The pole stays up.[claim: up]",
        "Then a second one.",
        "- an item that falls",
        "- another, with CODE and MATH",
        "| a | b |",
        "Last one.",
    ]
    assert tags(found[0]) == ["up"] and reports_outcome(found[2]) and not reports_outcome(found[3])


def test_the_check_lists_every_offending_sentence(tmp_path):
    nb = {
        "cells": [
            {
                "cell_type": "markdown",
                "metadata": {},
                "source": ["PPO beats SAC. It is 3x faster."],
            },
            {"cell_type": "markdown", "metadata": {}, "source": ["It learns. [claim: learns]"]},
            {"cell_type": "markdown", "metadata": {}, "source": ["It reaches. [claim: missing]"]},
            {
                "cell_type": "code",
                "metadata": {},
                "source": ['claim("learns", "s", True, "m")\nclaim("learns", "s", True, "m")'],
                "outputs": [],
                "execution_count": None,
            },
        ]
    }
    path = tmp_path / "x.ipynb"
    path.write_text(json.dumps(nb))
    found = problems(path)
    assert "x.ipynb cell 0: untagged measured outcome: 'PPO beats SAC.'" in found
    assert "x.ipynb cell 0: untagged measured outcome: 'It is 3x faster.'" in found
    assert "x.ipynb cell 2: [claim: missing] has no claim('missing', ...) call" in found
    assert "x.ipynb: claim ID 'learns' is checked by 2 calls (one only)" in found
    assert len(found) == 4
