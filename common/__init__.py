"""The vocabulary every role shares, defined once; nothing here imports a role.

- Interfaces and contracts: ``interfaces`` (pose source, transition sink,
  weight source, policy), ``spec`` (the observation and action spec),
  ``errors`` (the exceptions a user can act on), ``config`` (typed configs:
  flags, config files and what gets saved, from one schema).
- The wire: ``codec`` (msgpack messages with a schema version), ``keys``
  (every Zenoh key expression), ``transport`` (opening a Zenoh session),
  ``acl`` (each role's access-control rules), ``presence`` (one live process
  per role id), ``signing`` (signed weights).
- Processes and files: ``process`` (a role process's logging and its stop on
  SIGINT/SIGTERM), ``files`` (atomic writes), ``runs`` (a run folder's
  layout).
- The policy: ``policy`` (the actor network and the policy file),
  ``rowwise`` (its forward pass one row at a time, for serving).
- Worlds and simulation: ``world`` (map_server grids), ``apartments`` (the
  built-in flats and the flat generator), ``catalog`` (worlds by name and the
  flat splits), ``maps/`` (the built-in map files), ``robot``, ``raycast``
  and ``sim`` (the unicycle robot, its LiDAR and its odometry), ``occupancy``
  (known-pose mapping and completeness), ``planning`` (grid paths for
  scripted routes and the frontier baseline), ``render`` (pictures of a run).
"""
