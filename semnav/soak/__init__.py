"""The reliability suite (`semnav soak`, `make reliability`): RELIABILITY.md's promises checked
against real processes over Zenoh on loopback. `procs` starts and talks to them, `publish` is the
publisher process (sensors, floods, fuzz), `suite` runs the checks and prints the table."""
