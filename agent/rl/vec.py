"""A vectorised env that steps its envs on a few threads of this process.

SB3's ``DummyVecEnv`` steps the envs one after the other; its ``SubprocVecEnv`` steps them in
parallel in one process each, paying for pickling every observation through a pipe (on 2 cores
it is slower than stepping in-process, docs/results.md). :class:`ThreadVecEnv` is
``DummyVecEnv`` with its step spread over ``n_threads`` threads: the tracking env spends most
of a step in code that releases the GIL (the numba render kernel, the scorer's torch forward),
so two threads step two envs at once on two cores, without copies between processes.

Each thread renders with one renderer thread and runs torch on one thread: the threads already
share the cores. An env is only ever stepped by one thread at a time, and each writes only its
own slot of the buffers, so the results are ``DummyVecEnv``'s (tested, bit for bit): the
same actions give the same observations, rewards, dones and infos, in env order.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from copy import deepcopy
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from agent.rl.threads import single_threaded_pool

__all__ = ["ThreadVecEnv"]


class ThreadVecEnv(DummyVecEnv):
    """``DummyVecEnv`` whose ``step`` runs the envs on ``n_threads`` threads at once.

    Args:
        env_fns: Factories of the envs (as for ``DummyVecEnv``).
        n_threads: Threads stepping the envs (at most one per env).
    """

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env[Any, Any]]], n_threads: int) -> None:
        super().__init__(list(env_fns))
        self.n_threads = max(1, min(int(n_threads), self.num_envs))
        self._pool = single_threaded_pool(self.n_threads, "firetwin-env")

    def step_wait(self) -> VecEnvStepReturn:
        """Step every env (in parallel), reset the finished ones; ``DummyVecEnv``'s result."""
        for error in self._pool.map(self._step_one, range(self.num_envs)):
            if error is not None:
                raise error
        return (
            self._obs_from_buf(),
            np.copy(self.buf_rews),
            np.copy(self.buf_dones),
            deepcopy(self.buf_infos),
        )

    def _step_one(self, env_idx: int) -> BaseException | None:
        """``DummyVecEnv.step_wait``'s body for one env; the error it raised, if any."""
        try:
            env = self.envs[env_idx]
            obs, reward, terminated, truncated, info = env.step(self.actions[env_idx])
            self.buf_rews[env_idx] = reward
            self.buf_infos[env_idx] = info
            self.buf_dones[env_idx] = terminated or truncated
            info["TimeLimit.truncated"] = truncated and not terminated
            if self.buf_dones[env_idx]:
                info["terminal_observation"] = obs
                obs, self.reset_infos[env_idx] = env.reset()
            self._save_obs(env_idx, obs)
        except BaseException as exc:  # re-raised in the caller's thread, in env order
            return exc
        return None

    def close(self) -> None:
        """Stop the threads and close the envs."""
        self._pool.shutdown(wait=True)
        super().close()
