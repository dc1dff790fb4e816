"""Ray actors of the closed loop: thin adapters that put the library's roles
(``dextog_dist.loop.roles``) and the store (``dextog_dist.loop.store``) behind Ray, with the
resources of their role from the config. Nothing here computes: it only places and restarts.
This module is the set of actor factories ``python -m dextog_dist.loop`` hands to the driver
(``dextog_dist.loop.driver.run``); the library never imports it."""

from __future__ import annotations

import time


class _Timed:
    """``timed(method, ...)`` returns (result, start, end, node id) of the work inside the actor,
    so the driver's ledger (``dextog_dist.loop.ledger``) can tell work from Ray's messaging and
    say where each call ran (an actor restarted after a node failure runs on another node)."""

    def ping(self) -> bool:
        """Answers once the actor's constructor ran: the driver times start-up apart from calls."""
        return True

    def timed(self, method: str, *args, **kwargs):
        import ray

        start = time.time()
        out = getattr(self, method)(*args, **kwargs)
        return out, start, time.time(), ray.get_runtime_context().get_node_id()


def _remote(cls, role, restarts: int, name: str):
    """The class as a Ray actor with its role's resources. Killed or crashed, Ray restarts it
    (``restarts`` times) and retries the call in flight; the name (per run) lets operators and
    the fault tests find it."""
    import ray

    timed_cls = type(cls.__name__, (cls, _Timed), {"__module__": cls.__module__})
    return ray.remote(num_cpus=role.num_cpus, num_gpus=role.num_gpus, resources=dict(role.resources) or None,
                      max_restarts=restarts, max_task_retries=restarts)(timed_cls).options(name=name)


def store_actor(cfg, root, run: str):
    from dextog_dist.loop.store import GraspStore

    # The store replays its segments when restarted: acknowledged records survive a crash.
    return _remote(GraspStore, cfg.loop.store, 3, f"{run}/store").remote(str(root))


def synthesiser_actors(cfg, run: str, count: int):
    from dextog_dist.loop.roles import SynthesisRole

    # Synthesis runs before any sampler or verifier exists and takes their slots: the first
    # ones with the samplers' resources, the rest with the verifiers' (so a cluster of GPU
    # samplers and CPU verifiers places them all at once).
    L = cfg.loop
    return [_remote(SynthesisRole, L.samplers if i < L.samplers.count else L.verifiers, 2,
                    f"{run}/synthesiser-{i}").remote(cfg) for i in range(count)]


def sampler_actors(cfg, text_dim: int, run: str):
    from dextog_dist.loop.roles import SamplerRole

    return [_remote(SamplerRole, cfg.loop.samplers, 2, f"{run}/sampler-{i}").remote(cfg, text_dim)
            for i in range(cfg.loop.samplers.count)]


def verifier_actors(cfg, run: str):
    from dextog_dist.loop.roles import VerifierRole

    return [_remote(VerifierRole, cfg.loop.verifiers, 2, f"{run}/verifier-{i}").remote(cfg)
            for i in range(cfg.loop.verifiers.count)]


def policy_learner_actor(cfg, out, run: str):
    from dextog_dist.loop.roles import PolicyLearnerRole

    return _remote(PolicyLearnerRole, cfg.loop.policy_learner, 1, f"{run}/policy-learner").remote(cfg, str(out))


def learner_actor(cfg, text_dim: int, out, run: str):
    from dextog_dist.loop.roles import LearnerRole

    return _remote(LearnerRole, cfg.loop.learner, 1, f"{run}/learner").remote(cfg, text_dim, str(out))
