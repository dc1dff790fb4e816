"""The cluster files agree with the config they run and the package they install: every role of
configs/cluster.yaml fits the node types of cluster/ray-cluster.yaml and cluster/rayjob.yaml (each
actor alone, and all the rounds' actors at once: the driver waits for all of them), the entry
point's config is where the working dir puts it, the run folder is on a volume every node mounts,
and the image installs every dependency of pyproject.toml at a pin inside its range."""

from __future__ import annotations

import json
import re
import shlex
import tomllib
from pathlib import Path

import pytest
import yaml

packaging = pytest.importorskip("packaging")
from packaging.requirements import Requirement  # noqa: E402

from dextog_dist.config import ConfigError, RoleConfig, load_config  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CLUSTER = ROOT / "cluster"


def _yaml(name: str) -> dict:
    return yaml.safe_load((CLUSTER / name).read_text())


def _launcher_nodes() -> list[tuple[str, dict, int]]:
    """(node type, resources of one node, how many nodes at most) of the cluster launcher file."""
    d = _yaml("ray-cluster.yaml")
    return [(name, {k: float(v) for k, v in t["resources"].items()},
             1 if name == d["head_node_type"] else int(t["max_workers"]))
            for name, t in d["available_node_types"].items()]


def _kuberay_nodes() -> list[tuple[str, dict, int]]:
    """The same for the RayJob: CPUs and GPUs from the container limits, custom resources from
    rayStartParams (a JSON object inside a YAML string, as KubeRay takes it)."""
    spec = yaml.safe_load((CLUSTER / "rayjob.yaml").read_text())["spec"]["rayClusterSpec"]

    def res(group: dict) -> dict:
        (c,) = group["template"]["spec"]["containers"]
        lim = c["resources"]["limits"]
        out = {"CPU": float(lim["cpu"]), "GPU": float(lim.get("nvidia.com/gpu", 0))}
        custom = group.get("rayStartParams", {}).get("resources")
        return {**out, **(json.loads(yaml.safe_load(custom)) if custom else {})}

    groups = [("head", res(spec["headGroupSpec"]), 1)]
    return groups + [(g["groupName"], res(g), int(g.get("maxReplicas", g["replicas"]))) for g in spec["workerGroupSpecs"]]


def _pod_templates() -> list[dict]:
    spec = yaml.safe_load((CLUSTER / "rayjob.yaml").read_text())["spec"]["rayClusterSpec"]
    return [spec["headGroupSpec"]["template"]] + [g["template"] for g in spec["workerGroupSpecs"]]


@pytest.fixture(scope="module")
def cfg():
    return load_config(ROOT / "configs" / "cluster.yaml")


def _demand(role: RoleConfig) -> dict:
    return {"CPU": role.num_cpus, "GPU": role.num_gpus, **role.resources}


def _rounds_actors(cfg) -> list[tuple[str, dict]]:
    L = cfg.loop
    roles = {"sampler": L.samplers, "verifier": L.verifiers, "learner": L.learner, "store": L.store}
    if L.verifier == "ppo":
        roles["policy_learner"] = L.policy_learner
    return [(name, _demand(r)) for name, r in roles.items() for _ in range(r.count)]


def _fits(node: dict, need: dict) -> bool:
    return all(node.get(k, 0.0) >= v - 1e-9 for k, v in need.items() if v > 0)


def _unplaced(nodes, actors) -> list[str]:
    """First-fit decreasing of the actors into every node the file allows; -> those left over."""
    free = [dict(res) for _, res, n in nodes for _ in range(n)]
    left = []
    for name, need in sorted(actors, key=lambda a: (-a[1].get("GPU", 0), -a[1].get("CPU", 0))):
        slot = next((f for f in free if _fits(f, need)), None)
        if slot is None:
            left.append(name)
            continue
        for k, v in need.items():
            slot[k] = slot.get(k, 0.0) - v
    return left


NODE_FILES = {"ray-cluster.yaml": _launcher_nodes, "rayjob.yaml": _kuberay_nodes}


@pytest.mark.parametrize("file", NODE_FILES)
def test_every_role_fits_its_node_type_and_all_fit_at_once(cfg, file):
    nodes = NODE_FILES[file]()
    for name, need in dict(_rounds_actors(cfg)).items():
        assert any(_fits(res, need) for _, res, _ in nodes), f"{file}: no node type has {need} for the {name}"
    assert _unplaced(nodes, _rounds_actors(cfg)) == [], f"{file}: the rounds' actors do not all fit at once"


@pytest.mark.parametrize("file", NODE_FILES)
def test_synthesis_actors_fit_at_once(cfg, file):
    # Synthesis takes the samplers' and the verifiers' slots, each with that role's resources.
    L = cfg.loop
    synth = [("synthesiser", _demand(L.samplers))] * L.samplers.count + \
        [("synthesiser", _demand(L.verifiers))] * L.verifiers.count
    assert _unplaced(NODE_FILES[file](), synth + [("store", _demand(L.store))]) == []


def test_entry_points_find_their_config_where_the_working_dir_puts_it():
    job = yaml.safe_load((CLUSTER / "rayjob.yaml").read_text())["spec"]
    argv = shlex.split(job["entrypoint"])
    assert argv[:3] == ["python", "-m", "dextog_dist.loop"]
    config = Path(argv[argv.index("--config") + 1])
    docker = (CLUSTER / "Dockerfile").read_text()
    (workdir,) = re.findall(r"^WORKDIR\s+(\S+)", docker, re.M)
    assert re.search(rf"^COPY\s+(--\S+\s+)*\.\s+({re.escape(workdir)}|\.)\s*$", docker, re.M), \
        "the Dockerfile must copy the repository into its WORKDIR"
    assert "working_dir" not in job.get("runtimeEnvYAML", ""), "the code is in the image: nothing to upload"
    # An absolute path inside the image's copy of the repository, naming a file that is there.
    assert config.is_absolute() and config.is_relative_to(workdir)
    assert (ROOT / config.relative_to(workdir)).is_file(), config
    # The launcher's job is submitted from the repository root with --working-dir .
    for text in ((CLUSTER / "ray-cluster.yaml").read_text(), (ROOT / "configs" / "cluster.yaml").read_text()):
        (cmd,) = re.findall(r"ray job submit --working-dir \. -- (python -m dextog_dist\.loop .*)", text)
        rel = shlex.split(cmd)[shlex.split(cmd).index("--config") + 1]
        assert (ROOT / rel).is_file(), rel


def test_the_run_folder_is_on_a_volume_every_node_mounts(cfg):
    run = Path(cfg.run_dir)
    assert run.is_absolute(), "configs/cluster.yaml run_dir must be a path every node mounts, not relative"
    d = _yaml("ray-cluster.yaml")
    mounts = [o.split("=", 1)[1].split(":") for o in d["docker"]["run_options"] if o.startswith("--volume=")]
    assert any(run.is_relative_to(inside) for _, inside in mounts), f"no container volume holds {run}"
    host = next(h for h, inside in mounts if run.is_relative_to(inside))
    assert any("mount" in c and host in c for c in d["initialization_commands"]), f"no host mounts {host}"
    claims = set()
    for t in _pod_templates():
        vols = {v["name"]: v for v in t["spec"]["volumes"]}
        (c,) = t["spec"]["containers"]
        m = [v for v in c["volumeMounts"] if run.is_relative_to(v["mountPath"])]
        assert m, f"{c['name']}: no volume mounted over {run}"
        claims.add(vols[m[0]["name"]]["persistentVolumeClaim"]["claimName"])
    assert len(claims) == 1  # one volume, the same on every pod


def test_the_image_installs_every_dependency_at_a_pin_inside_its_range():
    deps = [Requirement(d) for d in tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]]
    pins = {}
    for line in (CLUSTER / "requirements.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            r = Requirement(line)
            pins[r.name.lower()] = r
    for d in deps:
        pin = pins.get(d.name.lower())
        assert pin is not None, f"cluster/requirements.txt lacks {d.name}"
        (spec,) = pin.specifier
        assert spec.operator == "==", f"{pin}: pin an exact version"
        assert d.specifier.contains(spec.version, prereleases=True), f"{pin} is outside pyproject's {d}"
        assert pin.extras == d.extras, f"{pin}: extras differ from pyproject's {d}"
    docker = (CLUSTER / "Dockerfile").read_text()
    assert re.search(r"pip install .*-r /tmp/requirements\.txt", docker) and "COPY --chown=ray:users cluster/requirements.txt" in docker
    assert re.search(r"pip install .*-e \.", docker)  # the project itself (dextog_dist and actors)
    ray_pin = next(iter(pins["ray"].specifier)).version
    (base,) = re.findall(r"^FROM\s+rayproject/ray:(\S+?)-", docker, re.M)
    assert base == ray_pin, "the base image's Ray must be the pinned Ray: nodes and drivers of other versions refuse"
    spec = yaml.safe_load((CLUSTER / "rayjob.yaml").read_text())["spec"]["rayClusterSpec"]
    assert spec["rayVersion"] == ray_pin
    images = {c["image"] for t in _pod_templates() for c in t["spec"]["containers"]}
    assert images == {_yaml("ray-cluster.yaml")["docker"]["image"]}  # one image, the Dockerfile's, everywhere


def test_a_role_refuses_builtin_or_non_positive_resources():
    with pytest.raises(ConfigError, match="custom resources with positive amounts"):
        RoleConfig(resources={"GPU": 1})
    with pytest.raises(ConfigError, match=r"\['sampler'\]"):
        load_config(None, ["loop.samplers={resources: {sampler: 0}}"])
