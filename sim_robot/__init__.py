"""sim_robot: a software gateway and robot team that speaks the real daftc protocol."""
