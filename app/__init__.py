"""The ground station: the viser workstation, its command line, camera checks and benchmarks."""
