"""Reference trajectories, formation, Kanayama tracker, inverse kinematics, distributed SMC and the
inverse motor model (MODEL.md §1-2, §7, §10)."""
