"""Monte Carlo sweeps of closed-loop runs: specs, runners, statistics."""
