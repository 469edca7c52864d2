"""ROS 2 over rmw_zenoh, with Zenoh alone: the wire format, defined once.

- ``graph``: data keys, liveliness tokens (``NN``/``MP``/``MS``), the QoS
  string, the publisher GID and the per-sample attachment;
- ``messages``: CDR payloads through rosbags' Jazzy typestore, RIHS01 type
  hashes, and conversions between ROS messages and the project's poses,
  scans and occupancy grids;
- ``session``: a Zenoh client of the router (rmw_zenohd) and ``ROS_DOMAIN_ID``.

The nodes built on it live in ``curiosity_mapper/ros2/``.
"""
