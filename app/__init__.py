"""The ground station and the command: the viser workstation, the operator's station and its link end,
camera checks, replays and benchmarks (``app.bench``).

It may import every other package; no servo or tracking math lives here, and only the wiring and the
benches listed in tests/sim/test_truth_boundary.py touch the truth.
"""
