"""Plausible wrong implementations of every graded function, one module per lab.

``tests/mutants/labNN_name.py`` defines ``MUTANTS = {"grade_x": [wrong_fn, ...]}`` for the graders
of ``course_lib/grading/labNN_name.py``; ``tests/test_graders.py`` requires every one to be rejected.
"""
