# aws-bookstore: a TurtleBot3 Waffle Pi's SLAM map (map_saver) of AWS RoboMaker's
# bookstore world, unaltered; MIT-0 (common/maps/LICENSE-aws-robomaker).
# Starts: the free cell farthest from walls, then the farthest cells >= 0.6 m from
# walls, reachable from it (farthest-point sampling).
name: aws-bookstore
image: aws-bookstore.pgm
resolution: 0.05
origin:
- -10.0
- -10.0
- 0.0
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
starts:
- - -1.88
  - 5.38
  - 0.0
- - 6.48
  - -6.32
  - 0.0
- - -5.77
  - -5.77
  - 0.0
- - 5.18
  - 1.58
  - 0.0
