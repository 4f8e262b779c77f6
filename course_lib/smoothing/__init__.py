"""course_lib.smoothing (see DESIGN.md)."""
