"""The host runtime: clocks, the fixed-rate loop, the gateway session, the run log, the mission."""
