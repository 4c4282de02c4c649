"""The study layer: running seeds into run records (`batch`), grids of runs (`sweep`), timing
against baselines (`bench`) and the per-run figures (`plotting`)."""
