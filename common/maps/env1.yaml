name: env1
image: env1.pgm
resolution: 0.05
origin:
- -0.5
- -0.5
- 0.0
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
starts:
- - 2.3
  - 1.9
  - 0.0
- - 6.55
  - 6.6
  - 3.1416
- - 5.95
  - 1.9
  - 1.5708
- - 1.7
  - 6.6
  - -1.5708
