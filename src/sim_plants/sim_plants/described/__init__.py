"""A user's plant from a description file: the truth simulation of its `truth` block (ilc_core.description)."""
