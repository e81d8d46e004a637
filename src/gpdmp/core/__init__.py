"""Layer 1, the engines: DMPs, Gaussian processes, rotations; pure numpy/scipy, no robot knowledge."""
