"""The DDPG learner: networks, replay, rate limiting, checkpoints, and the
learner process that ingests transitions over Zenoh and publishes weights."""
