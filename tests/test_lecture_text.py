"""What the lectures say and how they show it, checked statically (issue 13).

Fast checks on the committed notebooks, no kernel: each lecture ends with "What to try" and
"Further reading"; tables are rendered, not printed; seed curves draw a solved run at the
evaluation return that stopped it; the discount has one range; numbers that the review found
typed into prose (E3, E4, E10) stay printed by code.
"""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LECTURES = sorted((ROOT / "lectures").glob("*.ipynb"))
NOTEBOOKS = LECTURES + sorted((ROOT / "solutions").glob("*/*.ipynb"))

#: The field's standards every course should point to (issue 13, "Further reading").
STANDARDS = {
    "Sutton and Barto": r"Sutton and (A\. )?Barto",
    "Bertsekas 2019": r"Bertsekas.*2019",
    "Schulman et al., PPO": r"Proximal policy optimization\s+algorithms",
    "Schulman et al., GAE": r"generalized advantage\s+estimation",
    "Hwangbo et al. 2019": r"Hwangbo",
    "Lee et al. 2020": r"Lee et al\.|J\. Lee",
    "Le Lidec et al. 2024": r"Le Lidec",
    "Suh et al. 2022": r"Suh",
    "Tedrake's notes": r"Tedrake, \*Underactuated Robotics\*",
    "Spinning Up": r"Spinning Up",
}


def cells(path: Path) -> list[dict]:
    return json.loads(path.read_text())["cells"]


def source(cell: dict) -> str:
    return "".join(cell["source"])


def markdown(path: Path) -> str:
    return "\n".join(source(c) for c in cells(path) if c["cell_type"] == "markdown")


def headings(path: Path) -> list[str]:
    return [
        line.lstrip("#").strip()
        for c in cells(path)
        if c["cell_type"] == "markdown"
        for line in source(c).splitlines()
        if line.startswith("#")
    ]


def further_reading(path: Path) -> str:
    text = markdown(path)
    return text.split("## Further reading", 1)[1] if "## Further reading" in text else ""


@pytest.mark.parametrize("path", LECTURES, ids=lambda p: p.stem)
def test_a_lecture_ends_with_what_to_try_then_further_reading(path):
    heads = headings(path)
    assert heads[-2:] == ["What to try", "Further reading"], heads[-3:]
    # "What to try" lists 2-4 experiments (each says what to expect: read by a person)
    text = markdown(path).split("## What to try", 1)[1].split("## Further reading", 1)[0]
    items = re.findall(r"^\d+\. ", text, flags=re.M)
    assert 2 <= len(items) <= 4, f"{path.name}: {len(items)} experiments in 'What to try'"


@pytest.mark.parametrize("path", LECTURES, ids=lambda p: p.stem)
def test_further_reading_opens_with_the_seeds_and_names_a_standard(path):
    reading = further_reading(path)
    first = re.search(r"^- (.*)", reading, flags=re.M)
    assert first and first.group(1).startswith("The seeds"), (path.name, first and first.group(0))
    assert any(re.search(p, reading) for p in STANDARDS.values()), path.name


def test_every_standard_of_the_field_is_read_somewhere():
    readings = "\n".join(further_reading(p) for p in LECTURES)
    missing = [name for name, pattern in STANDARDS.items() if not re.search(pattern, readings)]
    assert missing == []


def _calls(tree: ast.AST, name: str) -> list[ast.Call]:
    return [
        n
        for n in ast.walk(tree)
        if isinstance(n, ast.Call)
        and (getattr(n.func, "id", None) == name or getattr(n.func, "attr", None) == name)
    ]


def _code_cells(path: Path):
    for i, c in enumerate(cells(path)):
        if c["cell_type"] == "code":
            text = "\n".join(
                line for line in source(c).splitlines() if not line.lstrip().startswith(("%", "!"))
            )
            yield i, ast.parse(text)


@pytest.mark.parametrize("path", LECTURES, ids=lambda p: p.stem)
def test_tables_are_rendered_not_printed(path):
    """Before: ``print(success_table(...))`` showed a Markdown table as raw text (issue 13)."""
    for i, tree in _code_cells(path):
        for call in _calls(tree, "print"):
            for arg in call.args:
                for name in ("markdown_table", "success_table", "format_table"):
                    assert not _calls(arg, name), f"{path.name} cell {i} prints {name}(...)"
        last = tree.body[-1] if tree.body else None
        for call in _calls(tree, "show_table") + _calls(tree, "Markdown"):
            shown = (isinstance(last, ast.Expr) and last.value is call) or any(
                call in ast.walk(d) for d in _calls(tree, "display")
            )
            wrapped = any(call in ast.walk(m) and m is not call for m in _calls(tree, "Markdown"))
            assert shown or wrapped, f"{path.name} cell {i}: a table built but never displayed"


@pytest.mark.parametrize(
    "name", ["03_policy_gradient", "04_vanilla_policy_gradient", "05_ppo"], ids=str
)
def test_seed_curves_end_a_solved_run_at_its_evaluation_return(name):
    """E1: curves of runs that stop when solved come from ``return_curves`` (not the lagging
    training return of ``curves_on_grid``), and every seed is drawn with the median."""
    code = "\n".join(source(c) for c in cells(ROOT / "lectures" / f"{name}.ipynb"))
    assert "return_curves(" in code and "curves_on_grid(" not in code
    assert "plot_seeds(" in code and "bootstrap_median(" in code


def test_one_range_for_the_discount():
    """E7: gamma is in [0, 1] everywhere; lecture 1 also quotes the slides' ]0, 1[ as theirs."""
    for path in NOTEBOOKS:
        for match in re.finditer(r"gamma\s*\\in\s*(?:\\,\s*)?(.{6})", markdown(path)):
            if match.group(1).startswith("]0, 1["):
                assert path.name.startswith("01_"), path.name
                continue
            assert match.group(1).startswith("[0, 1]"), (path.name, match.group(0))


@pytest.mark.parametrize(
    "lecture, typed",
    [
        ("01b_environments", "the non-smooth system of lecture 9"),  # E3: another system
        ("01b_environments", "2.16 N"),  # E3: printed from the env's parameters
        ("02_value_iteration", "McQueen"),  # E4
        ("02_value_iteration", "17^4"),  # E4: the grid is 11 x 11 x 17 x 17, 35,000 states
        ("06_rl_for_robots", "about 120 ms"),  # E10
        ("07_sim_to_real", "9/10, 5/10 and 0/10"),  # E10
        ("10_learn_or_optimize", "0.012-0.016"),  # E10
        ("08_trajectory_optimization", "3.2 N"),  # the threshold is printed from the model
        ("09_randomized_smoothing", "3.2 N"),
        ("10_learn_or_optimize", "3.2 N"),
        ("08_trajectory_optimization", "d + 1 = 51"),  # central differences cost 2d, printed
        ("03_policy_gradient", r"\approx 0.007"),  # 0.99^499, printed
        ("05_ppo", "7 times fewer"),  # gradient steps per 1024 env steps, printed
        ("06_rl_for_robots", "in our trials"),  # an unmeasured claim
    ],
)
def test_a_number_the_review_found_typed_is_printed_instead(lecture, typed):
    assert typed not in " ".join(markdown(ROOT / "lectures" / f"{lecture}.ipynb").split())


def test_the_two_dry_friction_systems_are_the_ones_lecture_1b_prints():
    """E3: the env of lecture 1b and the Pinocchio task of lectures 8-10 differ (mu, threshold,
    pole); lecture 1b prints both from the models instead of naming one as the other."""
    import gymnasium as gym
    import numpy as np

    import course_lib  # noqa: F401
    from course_lib.oc.models import CartPoleParams
    from course_lib.oc.tasks import dry_friction_cartpole

    with gym.make("course/CartPoleDryFriction-v0") as env:
        p = env.unwrapped.model.params
    env_threshold = p.friction * (p.masscart + p.masspole) * p.gravity
    task, q = dry_friction_cartpole(), CartPoleParams()
    task_mu = task.sim.friction / ((q.cart_mass + q.pole_mass) * q.gravity)
    assert env_threshold == pytest.approx(2.16, abs=0.01)
    assert task.sim.friction == pytest.approx(3.24, abs=0.01) and task_mu == pytest.approx(0.3)
    assert task.q0[1] == pytest.approx(np.pi)  # hanging, while the env balances upright
    code = source(cells(ROOT / "lectures" / "01b_environments.ipynb")[11])
    assert "mu = 0.3" not in code and "sim.friction" in code
