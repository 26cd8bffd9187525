"""Projective geometry, task encodings and control laws of the paper's section 2 (see DESIGN.md)."""
