"""Ray actors of the closed loop: thin adapters that put the library's roles
(``dextog_dist.loop.roles``) and the store (``dextog_dist.loop.store``) behind Ray, with the
resources of their role from the config. Nothing here computes: it only places and restarts."""

from __future__ import annotations


def _remote(cls, role, restarts: int):
    import ray

    return ray.remote(num_cpus=role.num_cpus, num_gpus=role.num_gpus, max_restarts=restarts,
                      max_task_retries=restarts)(cls)


def store_actor(cfg, root):
    from dextog_dist.loop.store import GraspStore

    # The store replays its segments when restarted: acknowledged records survive a crash.
    return _remote(GraspStore, cfg.loop.store, restarts=3).remote(str(root))


def synthesiser_actors(cfg):
    from dextog_dist.loop.roles import Synthesiser

    return [_remote(Synthesiser, cfg.loop.samplers, restarts=2).remote(cfg) for _ in range(cfg.loop.samplers.count)]


def sampler_actors(cfg, text_dim: int):
    from dextog_dist.loop.roles import Sampler

    return [_remote(Sampler, cfg.loop.samplers, restarts=2).remote(cfg, text_dim) for _ in range(cfg.loop.samplers.count)]


def verifier_actors(cfg):
    from dextog_dist.loop.roles import Verifier

    return [_remote(Verifier, cfg.loop.verifiers, restarts=2).remote(cfg) for _ in range(cfg.loop.verifiers.count)]


def learner_actor(cfg, text_dim: int, out):
    from dextog_dist.loop.roles import Learner

    return _remote(Learner, cfg.loop.learner, restarts=1).remote(cfg, text_dim, str(out))
