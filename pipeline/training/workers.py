"""Guided training envs stepped in worker processes, each worker holding a share of the envs.

A guided step is mostly the env's own physics, the frame and the CNN (``python -m pipeline bench
agents``), all of which one learner process runs on its one core. :class:`WorkerVecEnv` moves them
to ``workers`` processes: each holds a :class:`~pipeline.embedding.guidance.GuidanceVecEnv` of its share of
the envs and embeds their frames in one batch, so only 28-dim observations, rewards and infos
cross the pipes. SB3's ``SubprocVecEnv`` runs one env a process instead, which would embed every
frame alone (about 4 times the CNN's cost a frame in a batch: ``python -m pipeline bench agents``).

It pays where the machine has a core per worker besides the learner's: PPO, whose learner is
cheap, on a machine to itself. Env ``i`` gets the same seed as in one process, but a CNN batch of
another size rounds the last bits of an embedding differently, so a run with other ``workers``
is another run (``AlgoParams.workers`` is a param).
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper, VecEnvIndices

from pipeline.core.processes import die_with_parent

START_METHOD = "forkserver"  # as SB3's SubprocVecEnv: no fork of a process that runs threads (JAX)


def shares(n_envs: int, workers: int) -> list[range]:
    """The env indices of each worker: ``n_envs`` split into ``workers`` near-equal runs."""
    bounds = np.linspace(0, n_envs, workers + 1).round().astype(int)
    return [range(int(low), int(high)) for low, high in zip(bounds[:-1], bounds[1:], strict=True)]


# What a worker runs on its VecEnv, by name: SB3's VecEnv methods, with the indices its own.
_COMMANDS: dict[str, Callable[..., Any]] = {
    "step": lambda venv, actions: venv.step(actions),
    "reset": lambda venv: (venv.reset(), venv.unwrapped.reset_infos),
    "seed": lambda venv, seed: venv.seed(seed),
    "set_options": lambda venv, options: venv.set_options(options),
    "get_attr": lambda venv, name, indices: venv.get_attr(name, indices),
    "set_attr": lambda venv, name, value, indices: venv.set_attr(name, value, indices) or [],
    "env_method": lambda venv, name, args, kwargs, indices: venv.env_method(name, *args, indices=indices, **kwargs),
    "env_is_wrapped": lambda venv, wrapper, indices: venv.env_is_wrapped(wrapper, indices),
    "pilot_steering": lambda venv: venv.pilot_steering(),
    "close": lambda venv: venv.close(),
}


def _work(remote, parent_remote, make: CloudpickleWrapper) -> None:
    """A worker's loop: build its VecEnv, then run the commands the parent sends on it."""
    parent_remote.close()
    die_with_parent()  # a training killed before it closes its envs takes its workers with it
    try:
        venv = make.var()
        remote.send(("ok", (venv.num_envs, venv.observation_space, venv.action_space)))
        while True:
            command, args = remote.recv()
            try:
                result = _COMMANDS[command](venv, *args)
            except Exception as error:  # raised in the parent, with the worker's message
                remote.send(("error", error))
                continue
            remote.send(("ok", result))
            if command == "close":
                break
    except (EOFError, KeyboardInterrupt):  # the parent went away
        pass
    except Exception as error:  # building the envs failed
        remote.send(("error", error))
    finally:
        remote.close()


class WorkerVecEnv(VecEnv):
    """One VecEnv over the VecEnvs that ``makers`` build, each in a worker process of its own.

    :param makers: functions (pickled with cloudpickle), each returning one worker's VecEnv; their
        envs are numbered in order, and :meth:`seed` gives env ``i`` the seed ``seed + i``, as
        ``DummyVecEnv`` does.
    :param start_method: how the workers start (``multiprocessing``).
    """

    def __init__(self, makers: Sequence[Callable[[], VecEnv]], start_method: str = START_METHOD) -> None:
        context = multiprocessing.get_context(start_method)
        self.remotes, work_remotes = zip(*[context.Pipe() for _ in makers], strict=True)
        self.processes = []
        for work_remote, remote, make in zip(work_remotes, self.remotes, makers, strict=True):
            process = context.Process(target=_work, args=(work_remote, remote, CloudpickleWrapper(make)), daemon=True)
            process.start()
            self.processes.append(process)
            work_remote.close()
        self.closed = False
        try:
            built = [self._receive(remote) for remote in self.remotes]
        except Exception:
            self.close()
            raise
        self.sizes = [size for size, _, _ in built]
        self.offsets = np.cumsum([0, *self.sizes[:-1]]).tolist()
        _, observation_space, action_space = built[0]
        super().__init__(sum(self.sizes), observation_space, action_space)

    @staticmethod
    def _receive(remote) -> Any:
        status, value = remote.recv()
        if status == "error":
            raise value
        return value

    def _call(self, name: str, per_worker_args: Sequence[tuple]) -> list[Any]:
        """Run method ``name`` in every worker, with that worker's arguments; their results in order."""
        for remote, args in zip(self.remotes, per_worker_args, strict=True):
            remote.send((name, args))
        return [self._receive(remote) for remote in self.remotes]

    def _local(self, indices: VecEnvIndices) -> list[list[int]]:
        """Global env indices -> each worker's own indices."""
        wanted = set(self._get_indices(indices))
        return [
            [i - offset for i in range(offset, offset + size) if i in wanted]
            for offset, size in zip(self.offsets, self.sizes, strict=True)
        ]

    def _call_on(self, name: str, indices: VecEnvIndices, *args) -> list[Any]:
        """Method ``name`` (``get_attr``, ``env_method`` ...) of the workers that hold ``indices``,
        results concatenated in env order."""
        local = self._local(indices)
        workers = [w for w, chosen in enumerate(local) if chosen]
        for w in workers:
            self.remotes[w].send((name, (*args, local[w])))
        return [value for w in workers for value in self._receive(self.remotes[w])]

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        if seed is None:
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))
        return [s for seeds in self._call("seed", [(seed + offset,) for offset in self.offsets]) for s in seeds]

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        if not isinstance(options, list):
            options = [options] * self.num_envs
        self._call("set_options", [(options[o : o + s],) for o, s in zip(self.offsets, self.sizes, strict=True)])

    def reset(self) -> np.ndarray:
        observations, infos = zip(*self._call("reset", [()] * len(self.remotes)), strict=True)
        self.reset_infos = [info for worker_infos in infos for info in worker_infos]
        return np.concatenate(observations)

    def step_async(self, actions: np.ndarray) -> None:
        for remote, offset, size in zip(self.remotes, self.offsets, self.sizes, strict=True):
            remote.send(("step", (actions[offset : offset + size],)))

    def step_wait(self):
        results = [self._receive(remote) for remote in self.remotes]
        observations, rewards, dones, infos = zip(*results, strict=True)
        return (
            np.concatenate(observations),
            np.concatenate(rewards),
            np.concatenate(dones),
            [info for worker_infos in infos for info in worker_infos],
        )

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        for remote, process in zip(self.remotes, self.processes, strict=True):
            try:
                if process.is_alive():
                    remote.send(("close", ()))
                    remote.recv()
            except (EOFError, OSError):  # the worker is gone
                pass
            process.join(timeout=30)
            if process.is_alive():
                process.terminate()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._call_on("get_attr", indices, attr_name)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._call_on("set_attr", indices, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        return self._call_on("env_method", indices, method_name, method_args, method_kwargs)

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return self._call_on("env_is_wrapped", indices, wrapper_class)

    def pilot_steering(self) -> list[tuple[np.ndarray, float]]:
        """:meth:`pipeline.embedding.guidance.GuidanceVecEnv.pilot_steering` of every env, in order."""
        return [s for steering in self._call("pilot_steering", [()] * len(self.remotes)) for s in steering]

    def __del__(self) -> None:
        if not getattr(self, "closed", True):
            self.close()
