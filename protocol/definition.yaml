# daftc wire protocol: the one definition.
#
# Everything else is derived from this file: the Python message classes
# (protocol/messages.py), the C++ header the firmware includes
# (protocol/cpp/daftc_protocol.h), the golden vectors and protocol/README.md's
# tables.  Regenerate with:  python -m protocol.generate
#
# The schema hash that travels in HELLO/READY is the first 4 bytes (big-endian
# u32) of SHA-256 over this file's canonical JSON form (see protocol/schema.py),
# so comments and key order do not change it; any change to a message does.
#
# Conventions
#   * all multi-byte integers are little-endian (the AVR's native order)
#   * types: u8 u16 u32 i8 i16 i32, and bytesN for N raw bytes (bytes4, bytes5)
#   * `min`/`max` are in raw (wire) units and are checked on encode and decode
#   * `scale` converts raw to physical units: physical = raw * scale [unit]
#   * `legs`: which links carry the message.
#       serial  host <-> gateway, COBS framed with CRC-16 (see `framing`)
#       radio   gateway <-> robot, one nRF24L01 payload (see `radio`)
#   * `robot_field: true` means the message's first field is `robot` (the
#     robot's team address).  On the radio leg that field is not sent: the
#     radio pipe already names the robot.  The rest of the body is identical,
#     field for field (a held COMMAND is re-encoded each tick with the expiry
#     that remains; see protocol/README.md, "Radio payloads").

protocol_version: 2   # 2: radio schedule v2 (COMMAND_BATCH, GROUP, UPLINK, TELEMETRY_V2); a version-1 gateway is still served (protocol/versions.py)

framing:
  crc: CRC-16/IBM-3740     # a.k.a. CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, xorout 0
  crc_check: 0x29B1        # CRC of ASCII "123456789"
  crc_byte_order: big      # the CRC is appended high byte first
  delimiter: 0x00          # COBS removes every 0x00 from the frame body
  max_payload: 60          # bytes of message payload in one frame
  # raw frame = version(u8) msg_id(u8) payload(0..max_payload) crc16(2)  -> at most 64 bytes
  # encoded  = COBS(raw frame) + 0x00                                    -> at most 66 bytes

radio:
  max_payload: 32          # nRF24L01 hardware limit
  auth_trailer: 8          # reserved: u32 counter + u32 tag, filled in by the authentication issue
  max_body: 24             # = max_payload - auth_trailer; body = msg_id(u8) + fields
  # The nRF24L01 settings both ends use (protocol/README.md, "nRF24L01 settings").  Addresses
  # are 5 bytes in the order written to TX_ADDR / RX_ADDR_P1: byte 0 first (the chip's least
  # significant byte); robot i = CONFIG.address_base[0..3] then the byte i.
  nrf24:
    address_width: 5       # SETUP_AW = 0b11
    address_byte_order: lsb_first   # byte 0 of an address is written first and is its LSByte
    crc_bytes: 2           # CONFIG: EN_CRC = 1, CRCO = 1 (CRC-16)
    auto_ack: true         # EN_AA on every pipe: every exchange is acknowledged
    dynamic_payloads: true # FEATURE.EN_DPL + DYNPD: the body's length is the payload's
    ack_payloads: true     # FEATURE.EN_ACK_PAY: READY / TELEMETRY ride in the ACK
    robot_pipe: 1          # the robot listens on pipe 1 at its own address
    broadcast_pipe: 0      # radio schedule v2: the robot also hears GROUP broadcasts (no ACK) on pipe 0

# The shared settings: the firmware's build-time defaults (fw_config.h), the host's CONFIG
# defaults and the emulator's all come from here (generated into daftc_protocol.h as
# DAFTC_DEFAULT_* macros and into protocol/messages.py as DEFAULT_*).  Not covered by the schema
# hash: they are settings, not the wire format.
defaults:
  channel: 76              # nRF24L01 channel (2400 + n MHz)
  data_rate: rate_2mbps    # a data_rate enum name
  tick_us: 10000           # the gateway's radio tick
  retries: 2               # ARC wanted (the gateway clamps it so a tick's worst case fits)
  retry_delay: 1           # ARD code: (1 + 1) * 250 us = 500 us, room for a 24-byte ACK payload
  address_base: daft       # robot i listens on these 4 bytes then the byte i, in TX_ADDR order (LSByte first)
  failsafe_ms: 100         # robot: motors off (latched) after this long without a newer COMMAND
  max_robots: 16           # robots one gateway schedules (ATmega328P: its slot table fits in RAM)

enums:
  role:
    host: 0
    gateway: 1
    robot: 2
  data_rate:
    rate_1mbps: 0
    rate_2mbps: 1
    rate_250kbps: 2
  error_code:
    ok: 0                 # positive acknowledgement (e.g. of CONFIG)
    bad_crc: 1            # reserved: a v1 gateway only counts damaged frames (protocol/README.md)
    bad_length: 2         # reserved, likewise
    unknown_message: 3
    version_mismatch: 4   # only for a robot's READY (ref_id 0x02, detail robot); never for a serial frame
    schema_mismatch: 5    # HELLO: detail = low 16 bits of the gateway's hash; robot READY: detail = robot
    out_of_range: 6
    unknown_robot: 7
    queue_full: 8         # reserved
    not_configured: 9     # COMMAND / ROBOT_ADDRESS before the first CONFIG
    busy: 10              # reserved

flags:
  command_flags:
    enable: 0             # bit 0: motors may run; a command without it stops them and keeps the failsafe latched
    estop: 1              # bit 1: emergency stop, motors off and latched until a later enabled command
  capabilities:
    radio: 0              # the node has an nRF24L01
    motors: 1
    imu: 2
    encoders: 3
    emulated: 4           # the node is the software emulator (sim_robot), not real hardware
    pose_source: 5        # the node forwards an external pose measurement (POSE messages)
  telemetry_status:
    failsafe: 0           # no valid command within the timeout: motors are off (latched)
    watchdog_reset: 1     # the last reset was caused by the AVR watchdog
    estop_latched: 2      # an E-STOP was received and is still latched
    imu_error: 3          # the last IMU read failed; IMU fields hold the previous sample
    motors_enabled: 4     # the motor outputs are being driven
    brownout_reset: 5     # the last reset was a brown-out
    command_expired: 6    # the newest command's expiry passed before a new one came

messages:
  - name: HELLO
    id: 0x01
    legs: [serial]
    direction: host->gateway
    doc: >
      Asks the gateway to identify itself; the gateway answers with READY.
      The host sends it after opening the port and whenever it loses sync.
    fields:
      - {name: protocol_version, type: u8, doc: "the sender's protocol_version"}
      - {name: schema_hash, type: u32, doc: "the sender's schema hash"}

  - name: READY
    id: 0x02
    legs: [serial, radio]
    direction: gateway->host, robot->gateway
    frozen_prefix: 5
    doc: >
      Sent by the gateway at boot and in answer to HELLO; sent by a robot at boot
      as its first ACK payload.  The first two fields (5 bytes) never change
      between protocol versions, so a peer can always name both versions when
      they disagree.
    fields:
      - {name: protocol_version, type: u8}
      - {name: schema_hash, type: u32}
      - {name: build_id, type: u32, doc: "firmware build identifier (first 4 bytes of the build's git hash, or 0)"}
      - {name: role, type: u8, enum: role}
      - {name: capabilities, type: u16, flags: capabilities}
      - {name: max_robots, type: u8, max: 32, doc: "how many robots the gateway can schedule (0 for a robot)"}

  - name: COMMAND
    id: 0x10
    legs: [serial, radio]
    direction: host->gateway, gateway->robot
    robot_field: true
    doc: >
      Motor duty for one robot.  The gateway keeps the newest COMMAND per
      robot and sends it every tick until its expiry; the robot applies it
      only if seq is newer than the last it applied and stops its motors
      when the expiry passes.
    fields:
      - {name: robot, type: u8, max: 31, doc: "team address of the robot"}
      - {name: seq, type: u16, doc: "command sequence number, wraps; newer means (seq - last) mod 2^16 in 1..32767"}
      - {name: duty_left, type: i16, min: -255, max: 255, scale: 0.00392156862745098, unit: "fraction of supply", doc: "left motor duty; the full range of the 8-bit Timer0 PWM, sign is direction"}
      - {name: duty_right, type: i16, min: -255, max: 255, scale: 0.00392156862745098, unit: "fraction of supply", doc: "right motor duty"}
      - {name: flags, type: u8, flags: command_flags}
      - {name: expiry_ms, type: u16, min: 1, max: 1000, unit: ms, doc: "how long after reception the robot may keep applying this command"}

  - name: TELEMETRY
    id: 0x11
    legs: [serial, radio]
    direction: robot->gateway, gateway->host
    robot_field: true
    doc: >
      One robot's sensor sample, carried in the radio ACK payload (so it is
      one exchange old when the gateway receives it) and relayed to the host
      with the robot address in front.
    fields:
      - {name: robot, type: u8, max: 31}
      - {name: seq, type: u8, doc: "telemetry sequence number, wraps every 256 samples"}
      - {name: timestamp_ms, type: u16, unit: ms, doc: "robot clock (millis() mod 2^16) when the sample was taken; the host unwraps it"}
      - {name: last_command_seq, type: u16, doc: "seq of the last COMMAND the robot applied"}
      - {name: accel_x, type: i16, scale: 0.00059855, unit: "m/s^2", doc: "MPU-6050 raw, +-2 g range: 9.80665/16384"}
      - {name: accel_y, type: i16, scale: 0.00059855, unit: "m/s^2"}
      - {name: accel_z, type: i16, scale: 0.00059855, unit: "m/s^2"}
      - {name: gyro_x, type: i16, scale: 0.00013323124, unit: "rad/s", doc: "MPU-6050 raw, +-250 deg/s range: (pi/180)/131"}
      - {name: gyro_y, type: i16, scale: 0.00013323124, unit: "rad/s"}
      - {name: gyro_z, type: i16, scale: 0.00013323124, unit: "rad/s"}
      - {name: encoder_left, type: i16, unit: ticks, doc: "left wheel encoder count, wraps; the host unwraps it"}
      - {name: encoder_right, type: i16, unit: ticks, doc: "right wheel encoder count, wraps"}
      - {name: battery, type: u8, scale: 0.05, unit: V, doc: "battery voltage in 50 mV steps (0 to 12.75 V)"}
      - {name: status, type: u8, flags: telemetry_status}

  - name: POSE
    id: 0x12
    legs: [serial]
    direction: gateway->host
    doc: >
      An external pose measurement of one robot (camera or motion capture).
      The emulator sends one per robot per tick; a lab with a localisation
      system injects them on the same serial stream.  Without POSE the host
      dead-reckons the pose from TELEMETRY's encoders and gyro.
    fields:
      - {name: robot, type: u8, max: 31}
      - {name: timestamp_ms, type: u16, unit: ms, doc: "source clock mod 2^16 when the pose was measured"}
      - {name: x, type: i32, scale: 0.0001, unit: m}
      - {name: y, type: i32, scale: 0.0001, unit: m}
      - {name: heading, type: i16, min: -31416, max: 31416, scale: 0.0001, unit: rad, doc: "phi, wrapped to [-pi, pi]"}

  - name: COMMAND_BATCH
    id: 0x14
    legs: [serial]
    direction: host->gateway
    doc: >
      Radio schedule v2 (protocol/README.md, "Radio leg v2"): four robots'
      command units, each copied verbatim to the radio by the gateway (which
      holds no keys).  A host sends ceil(n / 4) of them per tick to a gateway
      it runs in schedule v2 (protocol version 2).
    fields:
      - {name: batch_flags, type: u8, max: 1, doc: "bit 0 FIRST: the host tick's first batch"}
      - {name: robot0, type: u8, doc: "unit 0: robot 0..31, or 0xFF for an unused unit (the gateway checks the unit)"}
      - {name: duty_left0, type: i16, min: -255, max: 255}
      - {name: duty_right0, type: i16, min: -255, max: 255}
      - {name: flags0, type: u8, flags: command_flags}
      - {name: expiry_ms0, type: u16, max: 1000, unit: ms, doc: "1..1000 in a used unit (the robot checks it)"}
      - {name: ctr_lo0, type: u16, doc: "auth trailer: low 16 bits of the host->robot counter; the command's seq"}
      - {name: tag0, type: bytes4, doc: "auth trailer: AES-128-CMAC tag, 4 bytes (radio schedule v2)"}
      - {name: robot1, type: u8, doc: "unit 1: robot 0..31, or 0xFF for an unused unit (the gateway checks the unit)"}
      - {name: duty_left1, type: i16, min: -255, max: 255}
      - {name: duty_right1, type: i16, min: -255, max: 255}
      - {name: flags1, type: u8, flags: command_flags}
      - {name: expiry_ms1, type: u16, max: 1000, unit: ms, doc: "1..1000 in a used unit (the robot checks it)"}
      - {name: ctr_lo1, type: u16, doc: "auth trailer: low 16 bits of the host->robot counter; the command's seq"}
      - {name: tag1, type: bytes4, doc: "auth trailer: AES-128-CMAC tag, 4 bytes (radio schedule v2)"}
      - {name: robot2, type: u8, doc: "unit 2: robot 0..31, or 0xFF for an unused unit (the gateway checks the unit)"}
      - {name: duty_left2, type: i16, min: -255, max: 255}
      - {name: duty_right2, type: i16, min: -255, max: 255}
      - {name: flags2, type: u8, flags: command_flags}
      - {name: expiry_ms2, type: u16, max: 1000, unit: ms, doc: "1..1000 in a used unit (the robot checks it)"}
      - {name: ctr_lo2, type: u16, doc: "auth trailer: low 16 bits of the host->robot counter; the command's seq"}
      - {name: tag2, type: bytes4, doc: "auth trailer: AES-128-CMAC tag, 4 bytes (radio schedule v2)"}
      - {name: robot3, type: u8, doc: "unit 3: robot 0..31, or 0xFF for an unused unit (the gateway checks the unit)"}
      - {name: duty_left3, type: i16, min: -255, max: 255}
      - {name: duty_right3, type: i16, min: -255, max: 255}
      - {name: flags3, type: u8, flags: command_flags}
      - {name: expiry_ms3, type: u16, max: 1000, unit: ms, doc: "1..1000 in a used unit (the robot checks it)"}
      - {name: ctr_lo3, type: u16, doc: "auth trailer: low 16 bits of the host->robot counter; the command's seq"}
      - {name: tag3, type: bytes4, doc: "auth trailer: AES-128-CMAC tag, 4 bytes (radio schedule v2)"}

  - name: TELEMETRY_V2
    id: 0x16
    legs: [serial]
    direction: gateway->host
    doc: >
      Radio schedule v2: a robot's UPLINK relayed verbatim (TELEMETRY's fields,
      the robot's authentication-failure count, then the robot's authentication trailer), written as the UPLINK arrives
      in its slot; the host checks the trailer.
    fields:
      - {name: robot, type: u8, max: 31}
      - {name: seq, type: u8}
      - {name: timestamp_ms, type: u16, unit: ms}
      - {name: last_command_seq, type: u16}
      - {name: accel_x, type: i16, scale: 0.00059855, unit: "m/s^2"}
      - {name: accel_y, type: i16, scale: 0.00059855, unit: "m/s^2"}
      - {name: accel_z, type: i16, scale: 0.00059855, unit: "m/s^2"}
      - {name: gyro_x, type: i16, scale: 0.00013323124, unit: "rad/s"}
      - {name: gyro_y, type: i16, scale: 0.00013323124, unit: "rad/s"}
      - {name: gyro_z, type: i16, scale: 0.00013323124, unit: "rad/s"}
      - {name: encoder_left, type: i16, unit: ticks}
      - {name: encoder_right, type: i16, unit: ticks}
      - {name: battery, type: u8, scale: 0.05, unit: V}
      - {name: status, type: u8, flags: telemetry_status}
      - {name: auth_failures, type: u8, doc: "what the robot refused for authentication so far (units with a bad tag, replayed or before its counter reservation; v1 COMMAND/ESTOP of a keyed robot), wraps; covered by the tag"}
      - {name: ctr_lo, type: u16, doc: "auth trailer: low 16 bits of the robot->host counter"}
      - {name: tag, type: bytes4, doc: "auth trailer: AES-128-CMAC tag, 4 bytes"}

  - name: LINK_STATS
    id: 0x20
    legs: [serial]
    direction: gateway->host
    doc: >
      Radio counters for one robot and the gateway's own serial counters.
      The gateway sends one per robot in round-robin, one per tick.  All
      counters wrap.
    fields:
      - {name: robot, type: u8, max: 31}
      - {name: sent, type: u32, doc: "radio transmissions started for this robot"}
      - {name: acked, type: u32, doc: "transmissions acknowledged"}
      - {name: retries, type: u32, doc: "automatic retransmissions (sum of ARC_CNT)"}
      - {name: lost, type: u32, doc: "transmissions that failed after all retries"}
      - {name: signal_ok, type: u8, max: 1, doc: "last RPD bit: 1 if the last received power was above -64 dBm"}
      - {name: serial_crc_errors, type: u16}
      - {name: serial_framing_errors, type: u16, doc: "oversize, bad COBS, truncated, bad length or out of range"}
      - {name: serial_unknown, type: u16, doc: "another version, unknown message id, or a message the host never sends"}
      - {name: serial_overruns, type: u16, doc: "bytes dropped because a receive buffer was full"}
      - {name: uptime_ms, type: u32, unit: ms, doc: "gateway clock when the tick's radio work ended (names the tick)"}

  - name: ESTOP
    id: 0x30
    legs: [serial, radio]
    direction: host->gateway, gateway->robot
    doc: >
      Emergency stop for every robot.  The gateway forwards it to every
      configured robot at once and drops every held command; a robot switches
      its motors off and latches until an enabled COMMAND.
    fields:
      - {name: reason, type: u8, doc: "free code for the logs (0 operator, 1 host error, 2 host exit)"}

  - name: CONFIG
    id: 0x40
    legs: [serial]
    direction: host->gateway
    doc: >
      Radio settings and the tick.  Robot i's radio address is
      address_base (4 bytes, in the order sent, byte 0 written to the radio
      first) followed by the byte i, unless a ROBOT_ADDRESS overrides it.
      The gateway answers ERROR(ok) with detail = the ARC it uses | the ARD
      it uses << 8, or ERROR(out_of_range).
    fields:
      - {name: channel, type: u8, max: 125, doc: "nRF24L01 RF channel: 2400 + channel MHz"}
      - {name: data_rate, type: u8, enum: data_rate}
      - {name: tick_us, type: u16, min: 1000, max: 60000, unit: us, doc: "radio schedule period"}
      - {name: retries, type: u8, max: 15, doc: "auto-retransmit count (ARC)"}
      - {name: retry_delay, type: u8, max: 15, doc: "auto-retransmit delay, (n+1)*250 us (ARD)"}
      - {name: robot_mask, type: u32, doc: "bit i set: robot i is in the team"}
      - {name: address_base, type: "bytes4"}

  - name: ROBOT_ADDRESS
    id: 0x41
    legs: [serial]
    direction: host->gateway
    doc: "Sets one robot's 5-byte radio address explicitly (byte 0 written to the radio first).  The gateway answers ERROR(ok, detail=robot)."
    fields:
      - {name: robot, type: u8, max: 31}
      - {name: address, type: "bytes5"}

  - name: ERROR
    id: 0x7F
    legs: [serial]
    direction: gateway->host
    doc: >
      Acknowledgement (code ok) or refusal (NACK) of a host message, or an
      unsolicited report.  ref_id and ref_seq name the message concerned
      (ref_seq is the COMMAND seq, or 0).
    fields:
      - {name: code, type: u8, enum: error_code}
      - {name: ref_id, type: u8}
      - {name: ref_seq, type: u16}
      - {name: detail, type: u16, doc: "code-specific detail (e.g. the version or robot concerned)"}
