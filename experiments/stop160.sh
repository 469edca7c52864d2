#!/bin/bash
# Usage (in the folder where run 14's three seeds log to train_sN.log): stop160.sh PID0 PID1 PID2,
# the three train launchers' PIDs.
# Stop each seed's training (SIGINT: checkpoint, then exit 0) once its
# learner has passed 160.5k updates, so the 160k snapshot exists.
declare -A PID=([0]=$1 [1]=$2 [2]=$3)
left="0 1 2"
while [ -n "$left" ]; do
  next=""
  for s in $left; do
    u=$(tail -n 1 train_s$s.log | awk '{for(i=1;i<=NF;i++) if($i=="updates") print $(i+1)}')
    if [ -n "$u" ] && [ "$u" -ge 160500 ]; then kill -INT ${PID[$s]}; echo "seed $s stopped at $u updates $(date)"; else next="$next $s"; fi
  done
  left=$next; sleep 5
done
