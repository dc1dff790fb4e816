"""Starting Ray on loopback only (the recipe of shared/RAY.md): the environment variable before
Ray is imported, a private HOME holding ``ray_bootstrap_config.yaml`` (provider local) so the
dashboard's usage-stats module makes no cloud probes, ``address="local"`` for a fresh private
cluster, no dashboard."""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # before any import of ray


def _loopback_even_if_imported_early() -> None:
    """Ray reads the variable once, when it is first imported: a process that imported Ray
    before this module (a test's importorskip, a user's script) would bind to and probe the
    external interface. Its constant is set here to what the variable says."""
    from ray._private import ray_constants

    if os.environ.get("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER") == "0":
        ray_constants.ENABLE_RAY_CLUSTER = False


@contextmanager
def local_ray(num_cpus: int = 2):
    import ray

    if ray.is_initialized():  # a cluster the caller started (tests share one): use it as is
        yield ray
        return
    base = tempfile.mkdtemp(prefix="ray-")
    home = os.path.join(base, "home")
    os.makedirs(home)
    with open(os.path.join(home, "ray_bootstrap_config.yaml"), "w") as f:
        f.write("provider: {type: local}\n")
    old = os.environ.get("HOME")
    os.environ["HOME"] = home
    try:
        _loopback_even_if_imported_early()
        ray.init(address="local", num_cpus=num_cpus, _temp_dir=os.path.join(base, "t"), include_dashboard=False,
                 _node_ip_address="127.0.0.1", log_to_driver=False)
        yield ray
    finally:
        ray.shutdown()
        if old is None:
            os.environ.pop("HOME", None)
        else:
            os.environ["HOME"] = old
        # The private cluster's session folder (logs, sockets; ~14 MB a run) goes with it.
        import shutil

        shutil.rmtree(base, ignore_errors=True)
