"""Local Ray stays on loopback: a Ray start inside a fresh network namespace that has an
external address (192.0.2.2, TEST-NET-1) and a default route, traced with strace, connects to
no address outside 127.0.0.0/8, also when Ray was imported before the library (as a test's
importorskip does)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytest.importorskip("ray")
pytestmark = pytest.mark.xdist_group("ray")  # one Ray cluster at a time

ROOT = Path(__file__).resolve().parents[2]
PROBE = textwrap.dedent("""
    import sys
    if sys.argv[1] == "ray_first":
        import ray  # noqa: F401
    from dextog_dist.loop.raylocal import local_ray

    with local_ray(1) as ray:
        @ray.remote
        def f(x):
            return x + 1

        assert ray.get(f.remote(1)) == 2
    print("ok")
""")
NAMESPACE = """set -e
ip link set lo up
ip addr add 192.0.2.2/24 dev lo
ip route add default dev lo
exec timeout 240 strace -f -qq -e trace=connect,sendto,sendmsg -o "$1" "$2" "$3" "$4"
"""
ADDR = re.compile(r'inet_addr\("([0-9.]+)"\)|inet_pton\(AF_INET6, "([^"]+)"')


def _namespaces_work() -> str | None:
    """Why the test cannot run here, or None."""
    for tool in ("unshare", "strace", "ip"):
        if shutil.which(tool) is None:
            return f"{tool} is not installed"
    r = subprocess.run(["unshare", "-n", "ip", "link", "set", "lo", "up"], capture_output=True, text=True)
    if r.returncode != 0:
        return f"network namespaces are not allowed here ({r.stderr.strip() or r.returncode})"
    return None


def _outside_loopback(trace: str) -> list[str]:
    out = []
    for v4, v6 in ADDR.findall(trace):
        addr = v4 or v6.removeprefix("::ffff:")
        if not (addr.startswith("127.") or addr in ("0.0.0.0", "::1", "::")):
            out.append(addr)
    return out


@pytest.mark.parametrize("order", ["library_first", "ray_first"])
def test_a_local_ray_start_talks_to_loopback_only(tmp_path, order):
    why = _namespaces_work()
    if why:
        pytest.skip(f"needs a network namespace with strace: {why}")
    probe, script, trace = tmp_path / "probe.py", tmp_path / "ns.sh", tmp_path / "trace"
    probe.write_text(PROBE)
    script.write_text(NAMESPACE)
    # As a fresh process would start: without the variable (this suite's conftest sets it), and
    # with a temp dir of its own, to see what the private cluster leaves behind.
    import tempfile

    scratch = Path(tempfile.mkdtemp(prefix="lb-"))  # short: Ray's socket paths must fit 107 bytes
    env = {k: v for k, v in os.environ.items() if k != "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"}
    env["TMPDIR"] = str(scratch)
    r = subprocess.run(["unshare", "-n", "bash", str(script), str(trace), sys.executable, str(probe), order],
                       cwd=ROOT, capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0 and "ok" in r.stdout, r.stderr[-2000:]
    text = "".join(p.read_text() for p in tmp_path.glob("trace*"))
    assert "connect(" in text  # the trace saw Ray's own (loopback) connections
    assert _outside_loopback(text) == []
    left = sorted(p.name for p in scratch.iterdir())
    shutil.rmtree(scratch, ignore_errors=True)
    assert left == []  # the cluster's session folder went with it


def test_the_trace_check_sees_an_external_connection():
    line = 'connect(7, {sa_family=AF_INET, sin_port=htons(53), sin_addr=inet_addr("8.8.8.8")}, 16) = 0\n'
    six = 'connect(9, {sa_family=AF_INET6, inet_pton(AF_INET6, "::ffff:192.0.2.2", &sin6_addr)}, 28) = 0\n'
    assert _outside_loopback(line + six) == ["8.8.8.8", "192.0.2.2"]
    assert _outside_loopback('connect(3, {inet_pton(AF_INET6, "::ffff:127.0.0.1", &x)}) = 0') == []
