"""Not implemented yet: Foxglove MCAP logs of a plan and of simulated runs."""
