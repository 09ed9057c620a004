"""The facility manager's side: commitment schedules, the leader's plan, simulation and the CLI."""
