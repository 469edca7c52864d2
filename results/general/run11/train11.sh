#!/bin/bash
# Run 11: run 10's configuration (guide kept on) + training episodes that end
# 30 actions after the map has no reachable frontier (crash penalty -10 as before).
cd /work/r11
S=$1
/work/venv11/bin/curiosity-mapper train --local --actors 2 --world flat:train --start random \
  --steps ${STEPS:-180000} --seed $S --out s$S --port $((18700 + 10*S)) \
  --actor-arg=--slam=truth --actor-arg=--noise.decay-until-version=2000 \
  --actor-arg=--frontier-sectors=8 --actor-arg=--frontier-field=8 \
  --actor-arg=--completeness-goal=0.99 --actor-arg=--crash-distance=0.25 \
  --actor-arg=--guide.probability=0.5 --actor-arg=--guide.until-version=10000 \
  --actor-arg=--explored-stop=30 \
  --learner-arg=--ddpg.hidden=256 --learner-arg=--policy-every=10000 $EXTRA
echo "exit $?" 
