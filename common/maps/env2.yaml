name: env2
image: env2.pgm
resolution: 0.05
origin:
- -0.5
- -0.5
- 0.0
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
starts:
- - 2.1
  - 2.25
  - 0.0
- - 7.25
  - 6.45
  - 3.1416
- - 7.25
  - 1.4
  - 1.5708
- - 2.1
  - 6.25
  - -1.5708
