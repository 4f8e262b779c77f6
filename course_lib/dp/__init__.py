"""course_lib.dp (see DESIGN.md)."""
