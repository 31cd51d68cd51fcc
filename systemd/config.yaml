# /etc/usv-companion/config.yaml: what `usv-companion run --config` reads when systemd starts it.
# Every key is the long option of `usv-companion run` with '-' written as '_'; an option given on
# the command line wins. The file is checked at start: a mistake stops the service with
# FILE:LINE: message in `journalctl -u usv-companion`.
#
# The service can read /etc/usv-companion (and /opt), and write only /var/lib/usv-companion and
# /var/log/usv-companion: keep the mission, vessel and key files in /etc/usv-companion.

# The MAVLink link to the autopilot, as a pymavlink connection string.
#   serial: /dev/ttyAMA0,921600   /dev/ttyACM0,115200   /dev/serial/by-id/usb-...,115200
#   UDP:    udpin:0.0.0.0:14550 (a router such as mavlink-router sends to us)
#           udpout:192.168.2.1:14550
connect: /dev/ttyAMA0,921600

# The mission to follow: a YAML mission file, or "vehicle" to download the autopilot's mission.
mission: /etc/usv-companion/mission.yaml

# The hull: a built-in profile (otter, cybership2-paper) or a vessel YAML file.
vessel: otter

# How set-points reach the autopilot:
#   guided-rate     SET_POSITION_TARGET_LOCAL_NED (speed, yaw rate) in GUIDED mode; start here
#   manual-rc       RC_CHANNELS_OVERRIDE ch1/ch3 in MANUAL mode
#   manual-control  MANUAL_CONTROL y/z in MANUAL mode
output: guided-rate

# Control loop rate, Hz.
rate: 50

# Our MAVLink system id. ArduPilot takes RC_CHANNELS_OVERRIDE and MANUAL_CONTROL only from its
# MAV_GCS_SYSID (SYSID_MYGCS on older firmware), 255 by default; the service refuses to engage a
# manual output when the two differ.
sysid: 255

# Telemetry older than this (s) gives a neutral set-point until fresh telemetry returns.
telemetry_timeout: 0.5

# Ask the autopilot for the output's mode and for arming by ourselves. Leave false on a boat
# with people near it: the operator arms and picks the mode, the service follows.
auto_engage: false

# Estimate the ocean current from GPS and the hull model, so that the law uses the velocity
# through the water: removes the steady cross-track offset a current otherwise leaves (docs/
# control.md). manual-rc and manual-control only (in guided-rate the autopilot sets the thrust).
current_observer: false

# The run log (CSV), under the logs directory the unit creates: one file per run,
# run-<UTC start time>.csv, with run.csv linking to the newest (docs/deploy.md, "The run logs").
log: /var/log/usv-companion/run.csv
# Run logs kept: at most this many files (this run's included) and this many MB in total.
log_keep: 20
log_max_mb: 1000

# MAVLink 2 signing, shared with the autopilot's. Without this section nothing is signed and
# unsigned traffic is accepted. With it, everything sent is signed and unsigned or wrongly signed
# messages that would steer the service (missions, commands, telemetry) are dropped and counted.
# signing:
#   # 32 bytes as 64 hex digits or base64, mode 0640 root:usv-companion. Make one with
#   #   python3 -c "import secrets; print(secrets.token_hex(32))"
#   # or, to match MAVProxy's `signing setup PASSPHRASE`, with
#   #   python3 -c "import hashlib,sys; print(hashlib.sha256(sys.argv[1].encode()).hexdigest())" PASSPHRASE
#   key_file: /etc/usv-companion/signing.key
#   # Where the last signing timestamp is kept, so it never goes backwards across restarts.
#   timestamp_file: /var/lib/usv-companion/signing-timestamp
#   # MAVLink link id of this link (0-255).
#   link_id: 0
