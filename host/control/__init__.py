"""Reference trajectories, formation, Kanayama tracker, inverse kinematics, distributed SMC and the
inverse motor model (docs/model.md §1-2, §7, §10)."""
