"""The actors role: the simulated apartment as a Gymnasium env, its rewards,
exploration, the frontier explorer, and the actor loop with its transports
(Zenoh and in-process). Imports only ``curiosity_mapper.common``.

The Gymnasium id ``curiosity_mapper/ApartmentExplore-v0`` is registered by
``curiosity_mapper.wiring`` (it wires the RBPF in for ``pose_source="rbpf"``).
"""
