"""curiosity-mapper: curiosity-driven RL exploration of apartments with RBPF SLAM.

The installed distribution has this one top-level package. Its layers, from
the ground up (each may import only the ones before it):

- ``curiosity_mapper.common``: the vocabulary every role shares (interfaces,
  observation spec, policy network and file, wire codec and keys, worlds,
  simulator, occupancy mapping).
- the roles, each importing only ``common``: ``curiosity_mapper.actors`` (the
  env, rewards, exploration, the actor loop and its Zenoh sender/receiver),
  ``curiosity_mapper.learner`` (DDPG, replay, ingest, checkpoints, the learner
  process) and ``curiosity_mapper.slam_service`` (the RBPF, its service and
  its client).
- this application package (CLI, launcher, serial runner, evaluation,
  reproduce, monitor, router, serving, probe, benches): the only code that
  imports more than one role, wiring them together through the interfaces.

In the repository the roles keep their top-level folders (``common/``,
``actors/``, ``learner/``, ``slam_service/``); ``pyproject.toml`` maps them
under this package.
"""

import gymnasium

__version__ = "0.2.0"

ENV_ID = "curiosity_mapper/ApartmentExplore-v0"
"""The Gymnasium id of the exploration env; ``gymnasium.make`` takes EnvConfig
fields as keyword arguments, and ``symmetric_actions=True`` for a [-1, 1]
action box (see :func:`curiosity_mapper.wiring.make_env`)."""

# Registered by name: the env, and the torch and numba it needs, load on the
# first make, not on this import. Gymnasium's module-prefixed id
# ("curiosity_mapper:curiosity_mapper/ApartmentExplore-v0") imports this module.
if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="curiosity_mapper.wiring:make_env")
