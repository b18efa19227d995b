"""Experiments built on the library: the paper's Section V and its variants
(:mod:`.paper`), and the finite-time theory checked against runs (:mod:`.theory`)."""
