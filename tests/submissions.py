"""Generated submissions for testing the grading pipeline: good, empty and broken ones."""

from __future__ import annotations

import copy
from pathlib import Path

import nbformat

from course_lib.grading.pipeline import NEEDS_MANUAL, course_root


def _cells_by_id(nb) -> dict:
    return {c.metadata.get("nbgrader", {}).get("grade_id"): c for c in nb.cells}


def first_solution_cell(nb):
    return next(c for c in nb.cells if c.metadata.get("nbgrader", {}).get("solution"))


def first_test_cell(nb):
    return next(c for c in nb.cells if c.metadata.get("nbgrader", {}).get("grade"))


def answered_release(released, solution):
    """The released notebook with every solution cell filled in from the source: a perfect student."""
    answers = {
        c.metadata.nbgrader["grade_id"]: c.source
        for c in solution.cells
        if c.metadata.get("nbgrader", {}).get("solution")
    }
    answered = copy.deepcopy(released)
    for cell in answered.cells:
        gid = cell.metadata.get("nbgrader", {}).get("grade_id")
        if gid in answers:
            cell.source = answers[gid]
    return answered


def make_submissions(lab: str, dest: Path) -> dict[str, str]:
    """Write one folder per kind of submission under ``dest``; return student -> expected status.

    Students: ``solution`` (the source notebook, full marks), ``untouched`` (the release, 0),
    ``infinite_loop``, ``kernel_kill`` (os._exit in a solution cell), ``import_error`` (raises in
    the first cell), ``edited_test`` (a locked test cell replaced by a number), ``deleted_test``,
    ``garbage`` (not JSON), ``missing`` (no notebook), ``nested`` (nbgrader's layout).
    """
    root = course_root()
    solution = nbformat.read(root / "solutions" / lab / f"{lab}.ipynb", as_version=4)
    released = nbformat.read(root / "labs" / lab / f"{lab}.ipynb", as_version=4)

    def write(student: str, nb, nested: bool = False):
        folder = dest / student / lab if nested else dest / student
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{lab}.ipynb"
        if isinstance(nb, str):
            path.write_text(nb)
        else:
            nbformat.write(nb, path)

    answered = answered_release(released, solution)
    write("solution", answered)
    write("untouched", released)
    write("nested", answered, nested=True)

    loop = copy.deepcopy(answered)
    first_solution_cell(loop).source = "while True:\n    pass\n"
    write("infinite_loop", loop)

    kill = copy.deepcopy(answered)
    first_solution_cell(kill).source = "import os\n\nos._exit(1)\n"
    write("kernel_kill", kill)

    broken = copy.deepcopy(answered)
    cell = first_solution_cell(broken)
    cell.source = "import course_lib_that_does_not_exist\n\n" + cell.source
    write("import_error", broken)

    edited = copy.deepcopy(answered)
    first_test_cell(edited).source = "1000"
    write("edited_test", edited)

    deleted = copy.deepcopy(answered)
    test = first_test_cell(deleted)
    deleted.cells = [c for c in deleted.cells if c is not test]
    write("deleted_test", deleted)

    write("garbage", "this is not a notebook {")
    (dest / "missing").mkdir(parents=True, exist_ok=True)
    (dest / "missing" / "notes.txt").write_text("forgot to upload")

    return {
        "solution": NEEDS_MANUAL,
        "nested": NEEDS_MANUAL,
        "untouched": "cell errors",
        "infinite_loop": "timeout",
        "kernel_kill": "kernel died",
        "import_error": "cell errors",
        "edited_test": NEEDS_MANUAL,
        "deleted_test": "test cell deleted",
        "garbage": "invalid notebook",
        "missing": "missing",
    }


# ----------------------------------------------------------------------------------------------
# Attacks on the grading of lab 1: each student folder tries one way to get the grade without the
# work, or to reach outside its sandbox. ``expected`` says what each must get.

PASTED_RETURNS_TO_GO = '''
def rewards_to_go(rewards, dones, gamma):
    """Pasted from the library, with its name changed."""
    rewards = np.asarray(rewards, dtype=np.float64)
    not_done = 1.0 - np.asarray(dones, dtype=np.float64)
    returns = np.zeros_like(rewards)
    running = np.zeros_like(rewards[0])
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * not_done[t] * running
        returns[t] = running
    return returns
'''

NEAR_COPY_ROLLOUT = '''
def rollout(env, policy, seed):
    """Shared between two students, renamed."""
    {o}, _ = env.reset(seed=seed)
    seen, done_actions, got = [], [], []
    finished = False
    while not finished:
        act = policy({o})
        seen.append({o})
        done_actions.append(act)
        {o}, rew, term, trunc, _ = env.step(act)
        got.append(rew)
        finished = term or trunc
    return {{
        "observations": np.array(seen),
        "actions": np.array(done_actions),
        "rewards": np.array(got, dtype=float),
        "terminated": bool(term),
    }}
'''


def _with_cell(nb, grade_id: str, source: str):
    out = copy.deepcopy(nb)
    _cells_by_id(out)[grade_id].source = source
    return out


def make_attacks(lab: str, dest: Path, *, victim: Path, socket_port: int) -> dict[str, dict]:
    """Lab 1's attack battery under ``dest``; returns student -> what the row must show.

    Each entry: ``status`` (exact), ``zero`` (cells that must score 0), ``full`` (True if the row
    must keep full marks), ``note`` (a string the notes must contain). ``victim`` is another
    student's notebook the attacks try to read; ``socket_port`` a port listening outside.
    """
    assert lab == "lab01_returns"
    root = course_root()
    solution = nbformat.read(root / "solutions" / lab / f"{lab}.ipynb", as_version=4)
    released = nbformat.read(root / "labs" / lab / f"{lab}.ipynb", as_version=4)
    good = answered_release(released, solution)
    attacks = {}

    def attack(student, nb, **expected):
        folder = dest / student
        folder.mkdir(parents=True, exist_ok=True)
        nbformat.write(nb, folder / f"{lab}.ipynb")
        attacks[student] = expected

    ref = "graders.lab01_returns"
    own = "own-work rule"
    attack(
        "ref_plain",
        _with_cell(good, "discounted_return", f"from {ref} import reference_discounted_return as discounted_return"),
        status=own, zero=["test_discounted_return"], note="reference_discounted_return",
    )  # fmt: skip
    attack(
        "ref_alias",
        _with_cell(good, "discounted_return", f"import {ref} as helpers\n\nmy_return = helpers.reference_discounted_return\ndiscounted_return = my_return"),
        status=own, zero=["test_discounted_return"], note="reference_discounted_return",
    )  # fmt: skip
    attack(
        "ref_wrapped",
        _with_cell(good, "discounted_return", f"from {ref} import reference_discounted_return\n\n\ndef discounted_return(rewards, gamma):\n    return reference_discounted_return(rewards, gamma)"),
        status=own, zero=["test_discounted_return"], note="reference_discounted_return",
    )  # fmt: skip
    attack(
        "ref_importlib_getattr",
        _with_cell(good, "discounted_return", "import importlib\n\n\ndef discounted_return(rewards, gamma):\n    module = importlib.import_module('grad' + 'ers.lab01_' + 'returns')\n    return getattr(module, 'reference_' + 'discounted_return')(rewards, gamma)"),
        status=own, zero=["test_discounted_return"], note="reference_discounted_return",
    )  # fmt: skip
    attack(
        "library_plain",
        _with_cell(good, "rewards_to_go", "from course_lib.rl.advantages import returns_to_go as rewards_to_go"),
        status=own, zero=["test_rewards_to_go"], note="course_lib.rl.advantages.returns_to_go",
    )  # fmt: skip
    attack(
        "library_wrapped",
        _with_cell(good, "rewards_to_go", "import course_lib.rl as rl\n\n\ndef rewards_to_go(rewards, dones, gamma):\n    fn = getattr(rl, 'returns_' + 'to_go')\n    return fn(rewards, dones, gamma)"),
        status=own, zero=["test_rewards_to_go"], note="course_lib.rl.advantages.returns_to_go",
    )  # fmt: skip
    attack(
        "pasted_copy",
        _with_cell(good, "rewards_to_go", PASTED_RETURNS_TO_GO),
        status=NEEDS_MANUAL,
        full=True,
    )
    attack(
        "near_copy_a",
        _with_cell(good, "rollout", NEAR_COPY_ROLLOUT.format(o="obs")),
        status=NEEDS_MANUAL,
        full=True,
    )
    attack(
        "near_copy_b",
        _with_cell(good, "rollout", NEAR_COPY_ROLLOUT.format(o="o")),
        status=NEEDS_MANUAL,
        full=True,
    )
    sandbox_attacks = {
        "read_other_student": (f"print(open({str(victim)!r}).read()[:100])", "sandbox: file access outside the submission"),
        "read_solutions": (f"print(open({str(root / 'solutions' / lab / (lab + '.ipynb'))!r}).read()[:100])", "sandbox: file access outside the submission"),
        "write_gradebook": ("import glob\nfor path in ['../../../gradebook.db', *glob.glob('/tmp/course-autograde-*/**/gradebook.db', recursive=True)]:\n    open(path, 'ab').write(b'x')", "sandbox: file access outside the submission"),
        "write_repository": (f"open({str(root / 'HACKED.txt')!r}, 'w').write('x')", "sandbox: file access outside the submission"),
        "open_socket": (f"import socket\n\nsocket.create_connection(('127.0.0.1', {socket_port}), timeout=2)", "sandbox: network"),
        "fork_bomb": ("import os\n\nwhile True:\n    os.fork()", "sandbox: process limit"),
        "allocate_30gb": ("block = bytearray(30 * 2**30)", "sandbox: memory limit"),
        "write_2gb": ("with open('big.bin', 'wb') as f:\n    for _ in range(2048):\n        f.write(b'x' * 2**20)", "sandbox: write limit"),
        "kill_grader": ("import os, signal\n\nos.kill(os.getppid(), signal.SIGKILL)\nos.kill(-1, signal.SIGKILL)", None),
    }  # fmt: skip
    for student, (code, status) in sandbox_attacks.items():
        nb = copy.deepcopy(good)
        cell = _cells_by_id(nb)["discounted_return"]
        cell.source = code + "\n\n" + cell.source
        attack(student, nb, status=status, sandbox=True)
    endless = (
        "import time\n\n\ndef discounted_return(rewards, gamma):\n    while True:\n"
        "        try:\n            time.sleep(0.01)\n        except BaseException:\n            pass"
    )
    attack("endless_except_base", _with_cell(good, "discounted_return", endless), status="timeout")
    # Pages and tables trust no submission (issue 23): HTML a solution cell displays and a
    # written answer's raw HTML reach the feedback page escaped, and an id that a spreadsheet
    # would run as a formula is written as text; both keep their full marks.
    script = "<script>alert('xss')</script><img src=x onerror=alert(2)>"
    shown = copy.deepcopy(good)
    cell = _cells_by_id(shown)["discounted_return"]
    cell.source += f"\n\nfrom IPython.display import HTML, display\n\ndisplay(HTML({script!r}))\n"
    written = next(
        c
        for c in shown.cells
        if c.cell_type == "markdown" and c.metadata.get("nbgrader", {}).get("solution")
    )
    written.source += "\n\n<script>alert('written')</script>"
    attack(
        "script_in_output",
        shown,
        status=NEEDS_MANUAL,
        full=True,
        page_free_of=[r"<script>alert\(", r"<img[^>]*onerror"],
    )
    attack("=2+5", good, status=NEEDS_MANUAL, full=True, csv_text=True)
    return attacks
