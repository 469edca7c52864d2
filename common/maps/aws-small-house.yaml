# aws-small-house: a TurtleBot3 Waffle Pi's SLAM map (map_saver) of AWS RoboMaker's
# small house world, unaltered; MIT-0 (common/maps/LICENSE-aws-robomaker).
# Starts: the free cell farthest from walls, then the farthest cells >= 0.6 m from
# walls, reachable from it (farthest-point sampling).
name: aws-small-house
image: aws-small-house.pgm
resolution: 0.05
origin:
- -12.5
- -12.5
- 0.0
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
starts:
- - 4.53
  - -2.32
  - 0.0
- - -8.72
  - -4.92
  - 0.0
- - -1.72
  - 4.88
  - 0.0
- - -2.42
  - -2.02
  - 0.0
