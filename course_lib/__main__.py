"""``python -m course_lib`` is the ``course`` command."""

from course_lib.cli.main import main

raise SystemExit(main())
