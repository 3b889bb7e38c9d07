"""In-process, lock-step reproductions of the paper's experiments."""
