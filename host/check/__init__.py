"""Pre-mission checks (``daftc check``; ``daftc run`` runs ``checks.before_run`` before it arms).

Through the real protocol (a :class:`~host.link.session.GatewaySession` on any port URL, also
``sim://SCENARIO``), the drive (:mod:`host.check.drive`) runs a short scripted session: a rest
window with every robot enabled at duty 0, then (``wheels``) each wheel spun alone at a low duty,
then (``failsafe``) a short drive followed by command loss.  Each family reads what came back
and gives one verdict per robot (:class:`~host.check.result.CheckResult`: pass/fail, why, fix):

=========  ==============================================================================
answers    every robot answers; link quality and round-trip time (host.check.answers)
versions   protocol version, schema and build id match (host.check.versions says what
           "match" means)
battery    battery above ``checks.min_battery_v``
imu        alive, gyro bias at rest, gravity on ``checks.gravity_axis``
wheels     each wheel's spin moves its encoder and the gyro the right way; swapped or reversed
           motors and encoders are named (host.check.wheels)
failsafe   the robot stops on command loss and TELEMETRY says so (host.check.failsafe)
auth       a keyed team only, always: the robot's uplinks authenticate with the host's key
           (host.check.keys; a key file problem or a robot without a key fails it first)
=========  ==============================================================================

A keyed team (the lab's ``auth.keys``, or an emulator with keyed robots) is driven through the
authenticated path, radio schedule v2 with the mission's sealing (host.check.drive).  With a
``gateways:`` section each gateway is checked in turn, on its own port, channel and radio ids,
and every verdict names it (``robot 3 (gateway 1) answers ...``; docs/security.md §12).

Thresholds: the lab configuration's ``checks:`` section (host.check.config.CheckConfig).
"""
