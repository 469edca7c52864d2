#!/bin/bash
# Run 13: run 11 (run 10 + the explored stop, 0.25 m line) with a crash penalty of -25
# instead of -10 (the -50 pilot stalled; run 12 moved the line to 0.30 m instead).
cd /work/r13
S=$1
/work/venv11/bin/curiosity-mapper train --local --actors 2 --world flat:train --start random \
  --steps ${STEPS:-180000} --seed $S --out s$S --port $((19100 + 10*S)) \
  --actor-arg=--slam=truth --actor-arg=--noise.decay-until-version=2000 \
  --actor-arg=--frontier-sectors=8 --actor-arg=--frontier-field=8 \
  --actor-arg=--completeness-goal=0.99 --actor-arg=--crash-distance=0.25 \
  --actor-arg=--guide.probability=0.5 --actor-arg=--guide.until-version=10000 \
  --actor-arg=--explored-stop=30 --actor-arg=--rewards.crash-penalty=-25 \
  --learner-arg=--ddpg.hidden=256 --learner-arg=--policy-every=10000 $EXTRA
echo "exit $?" 
