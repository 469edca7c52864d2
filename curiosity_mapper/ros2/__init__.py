"""ROS 2 nodes over rmw_zenoh, on Zenoh alone (no ROS install): ``node`` (a
small node: session, liveliness tokens, publishers with attachments,
subscriptions that count bad input, ``/clock``), and the three nodes ``sim``
(the simulator as a robot), ``slam`` (the RBPF) and ``explore`` (any policy).
The wire format is ``common/ros2``; ``docs/howto/ros2.md`` runs them beside ROS 2."""
