name: env3
image: env3.pgm
resolution: 0.05
origin:
- -0.5
- -0.5
- 0.0
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
starts:
- - 3.0
  - 6.7
  - 0.0
- - 7.35
  - 1.7
  - 1.5708
- - 7.55
  - 7.4
  - 3.1416
- - 1.8
  - 1.7
  - 1.5708
