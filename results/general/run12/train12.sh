#!/bin/bash
# Run 12: run 11 (run 10 + the explored stop) with the training crash line at 0.30 m
# instead of 0.25 m (the test line stays 0.20 m); crash penalty -10 as before.
cd /work/r12
S=$1
/work/venv11/bin/curiosity-mapper train --local --actors 2 --world flat:train --start random \
  --steps ${STEPS:-180000} --seed $S --out s$S --port $((18900 + 10*S)) \
  --actor-arg=--slam=truth --actor-arg=--noise.decay-until-version=2000 \
  --actor-arg=--frontier-sectors=8 --actor-arg=--frontier-field=8 \
  --actor-arg=--completeness-goal=0.99 --actor-arg=--crash-distance=0.30 \
  --actor-arg=--guide.probability=0.5 --actor-arg=--guide.until-version=10000 \
  --actor-arg=--explored-stop=30 \
  --learner-arg=--ddpg.hidden=256 --learner-arg=--policy-every=10000 $EXTRA
echo "exit $?" 
