"""course_lib.rl (see DESIGN.md)."""
