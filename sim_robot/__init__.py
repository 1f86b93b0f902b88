"""sim_robot: a software gateway and robot team that speaks the real daftc protocol.

Modules, from the bottom up:

``physics``    one robot's dynamics (docs/model.md §1-2) with two DC gear motors; pure
``faults``     actuator faults (LOCE abrupt/incipient, dead, stuck) as a pure schedule
``sensors``    IMU, encoders and the external pose measurement, as raw wire integers
``radio``      the nRF24L01 leg: random + Gilbert–Elliott loss, retries, latency
``robot``      the robot firmware's rules: newer seq, expiry, failsafe, E-STOP, ACK payload
``world``      one emulated robot: all of the above stepped in integer microseconds
``gateway``    the gateway emulator: serial protocol, radio schedule, outputs
``scenario``   the YAML scenario format and its loader (shipped files in ``scenarios/``)
``endpoints``  in-process, pty and socket endpoints; ``server`` the serve loop
``cli``        ``daftc sim``
``errors``     SimRobotError and its subclasses
"""
