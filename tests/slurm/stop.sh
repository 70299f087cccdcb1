#!/usr/bin/env bash
# Stop the test cluster of tests/slurm/start.sh (its queue goes with it).
scancel --user="$(id -un)" 2> /dev/null || true
pkill -x slurmd || true
pkill -x slurmctld || true
pkill -x munged || true
exit 0
