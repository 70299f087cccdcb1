#!/usr/bin/env bash
# A single-node Slurm cluster on this machine for the Slurm backend's tests: munge, slurmctld and
# slurmd as root, accounting off, the node as `slurmd -C` reports it. Installs Debian's
# slurm-wlm and munge when they are missing. Idempotent: a running cluster is left as it is.
# Stop it with tests/slurm/stop.sh.
set -euo pipefail
if ! command -v slurmctld > /dev/null || ! command -v munged > /dev/null; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq slurm-wlm munge > /dev/null
fi
if [ ! -s /etc/munge/munge.key ]; then
  mkdir -p /etc/munge
  dd if=/dev/urandom bs=1 count=128 of=/etc/munge/munge.key status=none
  chown munge:munge /etc/munge/munge.key 2>/dev/null || true
  chmod 600 /etc/munge/munge.key
fi
mkdir -p /run/munge /var/log/munge /var/lib/munge
chown -R munge:munge /run/munge /var/log/munge /var/lib/munge /etc/munge 2>/dev/null || true
if ! pgrep -x munged > /dev/null; then
  runuser -u munge -- /usr/sbin/munged
fi
node=$(slurmd -C | head -1)
conf=/etc/slurm/slurm.conf
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
sed -e "s|@NODE@|$node|" -e "s|@HOST@|$(hostname -s)|" "$(dirname "$0")/slurm.conf.in" > "$conf.new"
if ! cmp -s "$conf.new" "$conf"; then
  mv "$conf.new" "$conf"
  pkill -x slurmctld || true
  pkill -x slurmd || true
  sleep 1
else
  rm "$conf.new"
fi
pgrep -x slurmctld > /dev/null || slurmctld
pgrep -x slurmd > /dev/null || slurmd
for _ in $(seq 1 30); do
  if sinfo -h -o '%T' 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then
    sinfo
    exit 0
  fi
  scontrol update nodename="$(hostname -s)" state=resume > /dev/null 2>&1 || true
  sleep 1
done
echo "slurm did not come up: $(sinfo 2>&1)" >&2
exit 1
