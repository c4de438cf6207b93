#!/usr/bin/env bash
# Manual interoperability check: MAVProxy (PyPI "mavproxy") against rdv uav-bridge.
# Not run by CI (MAVProxy is not a project dependency). From a venv with MAVProxy:
#   python3 -m venv /tmp/interop && /tmp/interop/bin/pip install mavproxy
#   MAVPROXY=/tmp/interop/bin/mavproxy.py bash tests/interop/check_uav_mavproxy.sh
# Expect: "Detected vehicle 21:1", "Mode FBWB", "Received 7 parameters", COMMAND_ACKs
# (DO_SET_MODE ACCEPTED, ARM ACCEPTED, disarm DENIED), "AP: ..." status texts, ATTITUDE.
set -euo pipefail
here="$(cd "$(dirname "$0")/../.." && pwd)"
rdv="${RDV:-$here/.venv/bin/rdv}"
mavproxy="${MAVPROXY:-mavproxy.py}"
port="${PORT:-15125}"
state="$(mktemp -d)"
"$rdv" uav-bridge --swarm interop --id 21 --mavlink "udpout:127.0.0.1:$port" --speed 1 \
    --duration 16 2>"$state/bridge.log" &
{ sleep 5; echo "param show RDV*"; echo "mode GUIDED"; sleep 1; echo "arm throttle"; sleep 1
  echo "disarm"; sleep 1; echo "status ATTITUDE"; sleep 1; echo "mode FBWB"; sleep 2; } |
    timeout 25 "$mavproxy" --master="udpin:127.0.0.1:$port" --state-basedir="$state" 2>&1 |
    grep -v '^Unloading' || true
wait
cat "$state/bridge.log"
