"""Gymnasium environments of the course, their batched versions and the wrappers of the slides."""
