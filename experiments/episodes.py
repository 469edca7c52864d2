"""The episode loop the planner experiments share: reset, act until the env
ends the run, note the path at which completeness first reached a mark."""

from __future__ import annotations


def drive(env, policy, start: int = 0, seed: int = 0, mark: float = 0.95, until_finished=True):
    """One run of ``policy`` on ``env`` from ``start``: the last info and the
    true path (m) when completeness first reached ``mark`` (None: never).
    ``until_finished``: a policy's own ``finished`` also ends the run (else it
    stands still until the env's stopping rule does)."""
    obs, info = env.reset(seed=seed, options={"start": start})
    policy.reset()
    done, to_mark = False, None
    while not done:
        action = policy(obs)
        if until_finished and policy.finished:
            break
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        if to_mark is None and info["completeness"] >= mark:
            to_mark = float(info["trajectory_length"])
    return info, to_mark
