"""course_lib.oc (see DESIGN.md)."""
