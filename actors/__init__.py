"""Actors: the simulated apartment as a Gymnasium env, its rewards, and (later)
the actor processes that stream transitions to the learner.

Importing this package registers the env id ``curiosity_mapper/ApartmentExplore-v0``.
"""

import gymnasium

ENV_ID = "curiosity_mapper/ApartmentExplore-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="curiosity_mapper.actors.env:ApartmentExploreEnv")
