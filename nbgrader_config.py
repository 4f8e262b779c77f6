"""nbgrader settings of the course (nbgrader 0.9).

``course release`` and ``course autograde`` copy this file into a private work folder whose
``source/`` is ``solutions/``; nothing here points at the repository itself.
"""

c = get_config()  # noqa: F821 (provided by nbgrader)

c.CourseDirectory.course_id = "learn-or-optimize"
# The released stub of a solution block.
c.ClearSolutions.code_stub = {"python": "# YOUR CODE HERE\nraise NotImplementedError()"}
c.ClearSolutions.text_stub = "YOUR ANSWER HERE"
# Per-cell time limit while autograding; nbgrader honours Execute.timeout (not ExecutePreprocessor's).
# `course autograde --timeout S` overrides it.
c.Execute.timeout = 900  # lab 5 trains a design up to twice in one cell
c.Execute.interrupt_on_timeout = True
# Notebooks are executed with the kernel they name; the course's notebooks all name "python3".
c.ClearOutput.enabled = True
# Feedback pages (and formgrader's) show a submission's outputs and written answers as
# sanitized HTML: no <script>, event handler or javascript: URL that a student chose runs in a
# reader's browser.
c.HTMLExporter.sanitize_html = True
