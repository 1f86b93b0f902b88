"""Team logic: per-robot agents exchanging (e_i, ζ_i, NR_i) over a bus, reconfiguration rules, and the
per-tick entry point :class:`host.team.controller.TeamController`."""
