#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""Static checks of the container, cluster and dashboard files.

No Docker, Kubernetes, Envoy or Grafana runs here, so this reads the files
and checks what would break them at build, apply or run time:

  deploy/docker/Dockerfile, .dockerignore     stages, packages, user, health
  deploy/docker/diverlinkd.textproto          parses (server/config.proto)
  deploy/k8s/*.yaml, kustomization.yaml       objects, selectors, ports, probes
  deploy/k8s/envoy.yaml                       routing by session id to the pods
  deploy/k8s/diverlinkd.textproto             parses; ports match the pods
  deploy/grafana/diverlink-dashboard.json     panels use only exported metrics

    /usr/bin/python3 tests/deploy/static_check_test.py [--repo=DIR]
        [unittest options]
    /usr/bin/python3 tests/deploy/static_check_test.py [--repo=DIR] \\
        --list_dashboard_metrics

The second form prints the dashboard's metric names (histograms without
_bucket/_sum/_count), one a line, for a live test to look up in a real
scrape. Run it with Debian's /usr/bin/python3: it needs python3-yaml,
python3-protobuf and python3-grpc-tools (or protobuf-compiler). --repo
defaults to this checkout.

Every validator returns a list of problems (strings), and the Negative*
tests feed them broken copies of the real files, so that a validator that
stopped finding anything fails too.
"""

import argparse
import atexit
import copy
import glob
import importlib.util
import ipaddress
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import unittest

try:
    import yaml
except ImportError as error:  # Reported by the tests that need it.
    yaml = None
    YAML_IMPORT_ERROR = error

REPO_DEFAULT = os.path.abspath(
    os.path.join(os.path.dirname(__file__), "..", ".."))
SETTINGS = {"repo": REPO_DEFAULT}

# The metrics diverlinkd exports (server/server_metrics.cc), name -> type:
# the one list the dashboard is checked against. A histogram is named here
# without its _bucket, _sum and _count series.
KNOWN_METRICS = {
    "diverlink_build_info": "gauge",
    "diverlink_sessions": "gauge",
    "diverlink_active_streams": "gauge",
    "diverlink_sessions_opened_total": "counter",
    "diverlink_frames_received_total": "counter",
    "diverlink_frames_processed_total": "counter",
    "diverlink_frames_dropped_total": "counter",
    "diverlink_stage_duration_seconds": "histogram",
    "diverlink_decoder_events_total": "counter",
    "diverlink_instructions_total": "counter",
    "diverlink_frames_with_diver_total": "counter",
    "diverlink_diver_confidence": "histogram",
    "process_resident_memory_bytes": "gauge",
    "process_cpu_seconds_total": "counter",
}
HISTOGRAM_SUFFIXES = ("_bucket", "_sum", "_count")

SESSION_HEADER = "diverlink-session-id"  # What Envoy hashes (envoy.yaml).
GRPC_PORT = 50051
METRICS_PORT = 9464
INSTALL_PREFIX = "/opt/diverlink"
DEFAULT_SHUTDOWN_GRACE_S = 5.0  # server/config.proto's default.

SYSTEM_PROTO_INCLUDE = "/usr/include"  # google/protobuf/duration.proto
CONFIG_PROTO = os.path.join("server", "config.proto")

SPDX = "SPDX-License-Identifier: Apache-2.0"


def repo_path(*parts):
    return os.path.join(SETTINGS["repo"], *parts)


def read(path):
    with open(path, encoding="utf-8") as f:
        return f.read()


# --------------------------------------------------------------------------
# Small parsers shared by the validators.

DURATION = re.compile(r"^(\d+(?:\.\d+)?)s$")


def duration_s(value):
    """Seconds of a protobuf JSON/YAML duration ("0s", "2.5s"), else None."""
    if isinstance(value, str):
        m = DURATION.match(value)
        if m:
            return float(m.group(1))
    return None


QUANTITY = re.compile(r"^([0-9.]+)(m|k|M|G|T|Ki|Mi|Gi|Ti)?$")
QUANTITY_SCALE = {None: 1, "m": 1e-3, "k": 1e3, "M": 1e6, "G": 1e9,
                  "T": 1e12, "Ki": 2**10, "Mi": 2**20, "Gi": 2**30,
                  "Ti": 2**40}


def quantity(value):
    """A Kubernetes quantity ("250m", "1Gi", 2) as a float, else None."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    m = QUANTITY.match(str(value))
    if not m:
        return None
    return float(m.group(1)) * QUANTITY_SCALE[m.group(2)]


def split_host_port(address):
    """("host", port) of "host:port" or "[v6]:port"; None when malformed."""
    m = re.match(r"^\[([^\]]+)\]:(\d+)$", address) or \
        re.match(r"^([^:\[\]]*):(\d+)$", address)
    if not m or not 0 < int(m.group(2)) < 65536:
        return None
    return m.group(1), int(m.group(2))


def is_loopback(host):
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def selector_matches(selector, labels):
    """Whether a LabelSelector (matchLabels/matchExpressions) or a plain map
    (a Service's selector) selects labels. An empty selector: False (here
    every selector is meant to pick one workload)."""
    labels = labels or {}
    if not isinstance(selector, dict) or not selector:
        return False
    if "matchLabels" not in selector and "matchExpressions" not in selector:
        selector = {"matchLabels": selector}
    match_labels = selector.get("matchLabels") or {}
    expressions = selector.get("matchExpressions") or []
    if not match_labels and not expressions:
        return False
    for key, value in match_labels.items():
        if labels.get(key) != value:
            return False
    for e in expressions:
        key, op, values = e.get("key"), e.get("operator"), e.get("values", [])
        if op == "In" and labels.get(key) not in values:
            return False
        if op == "NotIn" and labels.get(key) in values:
            return False
        if op == "Exists" and key not in labels:
            return False
        if op == "DoesNotExist" and key in labels:
            return False
    return True


# --------------------------------------------------------------------------
# Kubernetes: the kustomization and the objects it applies.

KIND_API_VERSIONS = {
    "Namespace": "v1",
    "Service": "v1",
    "ConfigMap": "v1",
    "Secret": "v1",
    "ServiceAccount": "v1",
    "Deployment": "apps/v1",
    "HorizontalPodAutoscaler": "autoscaling/v2",
    "PodDisruptionBudget": "policy/v1",
    "NetworkPolicy": "networking.k8s.io/v1",
}


def load_yaml_docs(path):
    """The non-empty documents of a YAML file; raises yaml.YAMLError."""
    with open(path, encoding="utf-8") as f:
        return [d for d in yaml.safe_load_all(f) if d is not None]


def generator_files(kustomization):
    """{ConfigMap name: {key: file path relative to the kustomization}} of
    its configMapGenerator ("key=path" or "path" entries)."""
    out = {}
    for gen in kustomization.get("configMapGenerator") or []:
        files = {}
        for entry in gen.get("files") or []:
            key, _, path = entry.rpartition("=")
            files[key or os.path.basename(path)] = path
        out[gen.get("name")] = files
    return out


def check_kustomization(folder, kustomization):
    """Problems of deploy/k8s/kustomization.yaml: its kind, namespace, and
    that every file it names exists and every YAML file there is used."""
    problems = []
    k = kustomization or {}
    if k.get("apiVersion") != "kustomize.config.k8s.io/v1beta1":
        problems.append("kustomization: apiVersion %r" % k.get("apiVersion"))
    if k.get("kind") != "Kustomization":
        problems.append("kustomization: kind %r" % k.get("kind"))
    if not k.get("namespace"):
        problems.append("kustomization: no namespace")
    resources = k.get("resources") or []
    if not resources:
        problems.append("kustomization: no resources")
    used = {"kustomization.yaml"}
    for r in resources:
        used.add(os.path.normpath(r))
        if not os.path.isfile(os.path.join(folder, r)):
            problems.append("kustomization: resource %s does not exist" % r)
    generated = generator_files(k)
    for name, files in generated.items():
        if not name:
            problems.append("kustomization: a configMapGenerator has no name")
        if not files:
            problems.append("kustomization: ConfigMap %s has no files" % name)
        for key, path in files.items():
            used.add(os.path.normpath(path))
            if not os.path.isfile(os.path.join(folder, path)):
                problems.append("kustomization: ConfigMap %s: file %s does "
                                "not exist" % (name, path))
    for path in sorted(glob.glob(os.path.join(folder, "**", "*"),
                                 recursive=True)):
        rel = os.path.relpath(path, folder)
        if os.path.isfile(path) and rel not in used:
            problems.append("kustomization: %s is neither a resource nor a "
                            "generator file (left out by mistake?)" % rel)
    return problems


def pod_spec(obj):
    return (((obj.get("spec") or {}).get("template") or {}).get("spec")) or {}


def pod_labels(obj):
    return ((((obj.get("spec") or {}).get("template") or {})
             .get("metadata") or {}).get("labels")) or {}


def containers(obj):
    return pod_spec(obj).get("containers") or []


def container_ports(container):
    """{name or str(number): number} of a container's ports, by both name
    and number."""
    ports = {}
    for p in container.get("ports") or []:
        number = p.get("containerPort")
        if isinstance(number, int):
            ports[str(number)] = number
            if p.get("name"):
                ports[p["name"]] = number
    return ports


def resolve_port(port, ports):
    """The number a port reference (number or name) means, else None."""
    if port is None:
        return None
    return ports.get(str(port))


def image_name(image):
    """"registry/path/name:tag@digest" -> "name"."""
    name = (image or "").split("@")[0]
    name = name.rsplit("/", 1)[-1]
    return name.split(":")[0]


def is_diverlinkd(container):
    return image_name(container.get("image")) == "diverlinkd"


def probe_port(probe):
    for kind in ("grpc", "httpGet", "tcpSocket"):
        if isinstance(probe.get(kind), dict):
            return kind, probe[kind].get("port")
    if isinstance(probe.get("exec"), dict):
        return "exec", None
    return None, None


def config_paths(container, image_defaults):
    """Config files a container's process reads: --config=X, --config X,
    -c X, --config-path X in command + args; else its image's default
    (image_defaults[image name]["config"])."""
    argv = list(container.get("command") or []) + list(
        container.get("args") or [])
    paths = []
    for i, a in enumerate(argv):
        if a.startswith("--config=") or a.startswith("--config-path="):
            paths.append(a.split("=", 1)[1])
        elif a in ("-c", "--config", "--config-path") and i + 1 < len(argv):
            paths.append(argv[i + 1])
    if not paths and not container.get("command"):
        default = (image_defaults.get(image_name(container.get("image")))
                   or {}).get("config")
        if default:
            paths.append(default)
    return paths


def mounted_file(path, container, volumes, configmaps):
    """(ConfigMap name, key) that provides file `path` to the container
    through a configMap volume, else None."""
    for m in container.get("volumeMounts") or []:
        volume = volumes.get(m.get("name")) or {}
        cm = volume.get("configMap")
        if not cm:
            continue
        mount = m.get("mountPath", "").rstrip("/")
        keys = configmaps.get(cm.get("name")) or {}
        if m.get("subPath"):
            if path == mount and m["subPath"] in keys:
                return cm["name"], m["subPath"]
            continue
        if not path.startswith(mount + "/"):
            continue
        rel = path[len(mount) + 1:]
        items = cm.get("items")
        if items:
            for item in items:
                if item.get("path") == rel and item.get("key") in keys:
                    return cm["name"], item["key"]
        elif rel in keys:
            return cm["name"], rel
    return None


def check_container(where, c, volumes, configmaps, image_defaults, pod_sc):
    problems = []
    name = c.get("name") or "?"
    where = "%s container %s" % (where, name)
    if not c.get("name"):
        problems.append("%s: no name" % where)
    if not c.get("image"):
        problems.append("%s: no image" % where)
    ports = container_ports(c)
    if not ports:
        problems.append("%s: no ports" % where)
    for p in c.get("ports") or []:
        if not isinstance(p.get("containerPort"), int) or \
                not 0 < p["containerPort"] < 65536:
            problems.append("%s: bad containerPort %r"
                            % (where, p.get("containerPort")))
    for kind in ("readinessProbe", "livenessProbe"):
        probe = c.get(kind)
        if not isinstance(probe, dict):
            problems.append("%s: no %s" % (where, kind))
            continue
    for kind in ("readinessProbe", "livenessProbe", "startupProbe"):
        probe = c.get(kind)
        if not isinstance(probe, dict):
            continue
        handler, port = probe_port(probe)
        if handler is None:
            problems.append("%s: %s has no handler" % (where, kind))
        elif handler == "grpc" and not isinstance(port, int):
            problems.append("%s: %s: a grpc probe's port must be a number, "
                            "not %r" % (where, kind, port))
        elif handler != "exec" and resolve_port(port, ports) is None:
            problems.append("%s: %s probes port %r, which the container does "
                            "not expose" % (where, kind, port))
    if is_diverlinkd(c):
        grpc_port = ports.get("grpc")
        if grpc_port is None:
            problems.append("%s: no port named grpc" % where)
        for kind in ("startupProbe", "readinessProbe", "livenessProbe"):
            handler, port = probe_port(c.get(kind) or {})
            if handler != "grpc" or port != grpc_port:
                problems.append("%s: %s must be a grpc probe on the grpc port "
                                "%s (got %s %r)" % (where, kind, grpc_port,
                                                    handler, port))
        sc = dict(pod_sc or {})
        sc.update(c.get("securityContext") or {})
        if not (sc.get("runAsNonRoot") is True or
                (isinstance(sc.get("runAsUser"), int) and sc["runAsUser"])):
            problems.append("%s: not set to run as a non-root user" % where)
        if sc.get("runAsUser") == 0:
            problems.append("%s: runAsUser 0" % where)
        if (c.get("securityContext") or {}).get(
                "readOnlyRootFilesystem") is not True:
            problems.append("%s: readOnlyRootFilesystem is not true" % where)
        uid = (image_defaults.get("diverlinkd") or {}).get("uid")
        if uid is not None and sc.get("runAsUser") not in (None, uid):
            problems.append("%s: runAsUser %r, the image's user is %r"
                            % (where, sc.get("runAsUser"), uid))
        resources = c.get("resources") or {}
        for r in ("cpu", "memory"):
            request = quantity((resources.get("requests") or {}).get(r))
            limit = quantity((resources.get("limits") or {}).get(r))
            if request is None or limit is None:
                problems.append("%s: no %s request and limit" % (where, r))
            elif request > limit:
                problems.append("%s: %s request above its limit" % (where, r))
    for m in c.get("volumeMounts") or []:
        if m.get("name") not in volumes:
            problems.append("%s: mounts volume %r, which the pod does not "
                            "have" % (where, m.get("name")))
    for path in config_paths(c, image_defaults):
        if mounted_file(path, c, volumes, configmaps) is None:
            problems.append("%s: reads %s, which no ConfigMap volume "
                            "provides" % (where, path))
    return problems


def check_objects(objects, namespace, configmaps, image_defaults=None):
    """Problems of the objects kustomize applies: [(source file, object)].

    namespace: the kustomization's; configmaps: {name: {key: text}} of the
    generated and listed ConfigMaps; image_defaults: {image name: {"config":
    path its entrypoint reads, "uid": its user}} (from the Dockerfile)."""
    image_defaults = image_defaults or {}
    problems = []
    seen = set()
    by_kind = {}
    for source, obj in objects:
        if not isinstance(obj, dict):
            problems.append("%s: a document is not a mapping" % source)
            continue
        kind = obj.get("kind")
        name = (obj.get("metadata") or {}).get("name")
        where = "%s: %s %s" % (source, kind, name)
        if not obj.get("apiVersion") or not kind or not name:
            problems.append("%s: needs apiVersion, kind and metadata.name"
                            % where)
            continue
        if kind not in KIND_API_VERSIONS:
            problems.append("%s: unexpected kind" % where)
        elif obj["apiVersion"] != KIND_API_VERSIONS[kind]:
            problems.append("%s: apiVersion %s, expected %s"
                            % (where, obj["apiVersion"],
                               KIND_API_VERSIONS[kind]))
        if (kind, name) in seen:
            problems.append("%s: defined twice" % where)
        seen.add((kind, name))
        ns = obj["metadata"].get("namespace")
        if ns is not None and ns != namespace:
            problems.append("%s: namespace %s, the kustomization's is %s"
                            % (where, ns, namespace))
        by_kind.setdefault(kind, []).append((where, obj))

    configmaps = dict(configmaps)
    for _, obj in by_kind.get("ConfigMap", []):
        configmaps[obj["metadata"]["name"]] = obj.get("data") or {}

    deployments = by_kind.get("Deployment", [])
    hpa_targets = {}
    for where, hpa in by_kind.get("HorizontalPodAutoscaler", []):
        ref = (hpa.get("spec") or {}).get("scaleTargetRef") or {}
        hpa_targets[ref.get("name")] = hpa

    def selected(selector):
        return [(w, d) for w, d in deployments
                if selector_matches(selector, pod_labels(d))]

    for where, ns_obj in by_kind.get("Namespace", []):
        if ns_obj["metadata"]["name"] != namespace:
            problems.append("%s: not the kustomization's namespace %s"
                            % (where, namespace))

    for where, d in deployments:
        spec = d.get("spec") or {}
        selector = spec.get("selector") or {}
        if not selector.get("matchLabels") and \
                not selector.get("matchExpressions"):
            problems.append("%s: no selector" % where)
        elif not selector_matches(selector, pod_labels(d)):
            problems.append("%s: selector does not match the pod template's "
                            "labels" % where)
        ps = pod_spec(d)
        volumes = {}
        for v in ps.get("volumes") or []:
            volumes[v.get("name")] = v
            cm = v.get("configMap")
            if cm is not None and cm.get("name") not in configmaps:
                problems.append("%s: volume %s names ConfigMap %r, which is "
                                "neither generated nor defined"
                                % (where, v.get("name"), cm.get("name")))
            elif cm is not None:
                for item in cm.get("items") or []:
                    if item.get("key") not in configmaps[cm["name"]]:
                        problems.append("%s: ConfigMap %s has no key %r"
                                        % (where, cm["name"], item.get("key")))
        if not containers(d):
            problems.append("%s: no containers" % where)
        for c in containers(d):
            problems += check_container(where, c, volumes, configmaps,
                                        image_defaults,
                                        ps.get("securityContext"))
        if d["metadata"]["name"] in hpa_targets and "replicas" in spec:
            problems.append("%s: sets replicas while a "
                            "HorizontalPodAutoscaler scales it (an apply "
                            "would reset the count)"
                            % where)
        if any(is_diverlinkd(c) for c in containers(d)) and \
                not isinstance(ps.get("terminationGracePeriodSeconds"), int):
            problems.append("%s: no terminationGracePeriodSeconds" % where)

    for where, s in by_kind.get("Service", []):
        spec = s.get("spec") or {}
        targets = selected(spec.get("selector"))
        if not targets:
            problems.append("%s: selector %r matches no Deployment's pods"
                            % (where, spec.get("selector")))
            continue
        if not spec.get("ports"):
            problems.append("%s: no ports" % where)
        for p in spec.get("ports") or []:
            target = p.get("targetPort", p.get("port"))
            for dwhere, d in targets:
                if not any(resolve_port(target, container_ports(c))
                           for c in containers(d)):
                    problems.append("%s: port %s targets %r, which %s does "
                                    "not expose" % (where, p.get("name"),
                                                    target, dwhere))
            if spec.get("clusterIP") == "None" and target != p.get("port") \
                    and not any(resolve_port(target, container_ports(c)) ==
                                p.get("port") for _, d in targets
                                for c in containers(d)):
                problems.append("%s: headless, so port %s must equal the "
                                "container port it targets" % (where,
                                                               p.get("port")))

    for where, hpa in by_kind.get("HorizontalPodAutoscaler", []):
        spec = hpa.get("spec") or {}
        ref = spec.get("scaleTargetRef") or {}
        target = [d for w, d in deployments
                  if d["metadata"]["name"] == ref.get("name")]
        if ref.get("kind") != "Deployment" or not target:
            problems.append("%s: scaleTargetRef %s %s is no Deployment here"
                            % (where, ref.get("kind"), ref.get("name")))
        low, high = spec.get("minReplicas", 1), spec.get("maxReplicas")
        if not isinstance(high, int) or not isinstance(low, int) or \
                not 1 <= low <= high:
            problems.append("%s: minReplicas %r, maxReplicas %r"
                            % (where, low, high))
        metrics = spec.get("metrics") or []
        if not metrics:
            problems.append("%s: no metrics" % where)
        for m in metrics:
            resource = (m.get("resource") or {}).get("name")
            if m.get("type") == "Resource" and target and \
                    (m["resource"].get("target") or {}).get("type") == \
                    "Utilization":
                for c in containers(target[0]):
                    if quantity(((c.get("resources") or {}).get("requests")
                                 or {}).get(resource)) is None:
                        problems.append("%s: %s utilisation needs a %s "
                                        "request on container %s"
                                        % (where, resource, resource,
                                           c.get("name")))
        down = ((spec.get("behavior") or {}).get("scaleDown") or {})
        if not isinstance(down.get("stabilizationWindowSeconds"), int):
            problems.append("%s: no scaleDown stabilizationWindowSeconds"
                            % where)

    for where, pdb in by_kind.get("PodDisruptionBudget", []):
        spec = pdb.get("spec") or {}
        targets = selected(spec.get("selector"))
        if not targets:
            problems.append("%s: selector matches no Deployment's pods"
                            % where)
        if ("minAvailable" in spec) == ("maxUnavailable" in spec):
            problems.append("%s: needs exactly one of minAvailable and "
                            "maxUnavailable" % where)
        if isinstance(spec.get("minAvailable"), int):
            for _, d in targets:
                hpa = hpa_targets.get(d["metadata"]["name"])
                least = (hpa["spec"].get("minReplicas", 1) if hpa else
                         (d.get("spec") or {}).get("replicas", 1))
                if spec["minAvailable"] >= least:
                    problems.append("%s: minAvailable %d of %d replicas "
                                    "blocks every voluntary eviction"
                                    % (where, spec["minAvailable"], least))
        if spec.get("maxUnavailable") == 0:
            problems.append("%s: maxUnavailable 0 blocks every voluntary "
                            "eviction" % where)

    for where, np in by_kind.get("NetworkPolicy", []):
        spec = np.get("spec") or {}
        targets = selected(spec.get("podSelector"))
        if not targets:
            problems.append("%s: podSelector matches no Deployment's pods"
                            % where)
        if "Ingress" not in (spec.get("policyTypes") or []):
            problems.append("%s: policyTypes lacks Ingress" % where)
        for rule in spec.get("ingress") or []:
            for peer in rule.get("from") or []:
                if not any(k in peer for k in
                           ("podSelector", "namespaceSelector", "ipBlock")):
                    problems.append("%s: a from entry selects nothing" % where)
            for p in rule.get("ports") or []:
                for dwhere, d in targets:
                    if not any(resolve_port(p.get("port"), container_ports(c))
                               for c in containers(d)):
                        problems.append("%s: admits port %r, which %s does "
                                        "not expose" % (where, p.get("port"),
                                                        dwhere))
    return problems


def admitted_from(policies, pod_labels_, port_number, peer_labels):
    """Whether NetworkPolicies let pods with peer_labels (same namespace)
    reach port_number of pods with pod_labels_. No policy selecting the pods:
    everything is admitted."""
    selecting = [p for p in policies
                 if selector_matches((p.get("spec") or {}).get("podSelector"),
                                     pod_labels_)]
    if not selecting:
        return True
    for p in selecting:
        for rule in (p.get("spec") or {}).get("ingress") or []:
            ports = rule.get("ports")
            if ports and not any(x.get("port") == port_number for x in ports):
                continue
            peers = rule.get("from")
            if not peers:
                return True
            for peer in peers:
                if "namespaceSelector" in peer or "ipBlock" in peer:
                    continue
                if selector_matches(peer.get("podSelector"), peer_labels):
                    return True
    return False


# --------------------------------------------------------------------------
# Envoy.

HCM = "envoy.filters.network.http_connection_manager"
HCM_TYPE = ("type.googleapis.com/envoy.extensions.filters.network."
            "http_connection_manager.v3.HttpConnectionManager")
ROUTER_TYPE = ("type.googleapis.com/envoy.extensions.filters.http.router.v3."
               "Router")
UPSTREAM_HTTP = "envoy.extensions.upstreams.http.v3.HttpProtocolOptions"


def walk(value):
    yield value
    if isinstance(value, dict):
        for v in value.values():
            yield from walk(v)
    elif isinstance(value, list):
        for v in value:
            yield from walk(v)


def cluster_addresses(cluster):
    """[(address, port)] of a cluster's load_assignment."""
    out = []
    for group in ((cluster.get("load_assignment") or {})
                  .get("endpoints") or []):
        for e in group.get("lb_endpoints") or []:
            sa = (((e.get("endpoint") or {}).get("address") or {})
                  .get("socket_address") or {})
            out.append((sa.get("address"), sa.get("port_value")))
    return out


def envoy_routes(config):
    """[(listener name, port, hcm config, route)] of every HCM route."""
    out = []
    for listener in ((config.get("static_resources") or {})
                     .get("listeners") or []):
        port = ((listener.get("address") or {}).get("socket_address")
                or {}).get("port_value")
        for chain in listener.get("filter_chains") or []:
            for f in chain.get("filters") or []:
                if f.get("name") != HCM:
                    continue
                hcm = f.get("typed_config") or {}
                for vh in ((hcm.get("route_config") or {})
                           .get("virtual_hosts") or []):
                    for r in vh.get("routes") or []:
                        out.append((listener.get("name"), port, hcm, r))
    return out


def check_envoy(config, backend_host, backend_port, container_ports_=None):
    """Problems of Envoy's bootstrap: routes by the session id header onto a
    RING_HASH cluster of backend_host:backend_port over HTTP/2 with gRPC
    health checks. container_ports_: the Envoy container's port numbers,
    which every listener must be one of."""
    problems = []
    if not isinstance(config, dict):
        return ["envoy: not a mapping"]
    for v in walk(config):
        if isinstance(v, dict) and "@type" in v and \
                not str(v["@type"]).startswith("type.googleapis.com/envoy."):
            problems.append("envoy: unexpected @type %r" % v["@type"])
    admin = (((config.get("admin") or {}).get("address") or {})
             .get("socket_address") or {})
    if admin and not is_loopback(str(admin.get("address"))):
        problems.append("envoy: the admin interface listens on %r, not "
                        "loopback" % admin.get("address"))
    static = config.get("static_resources") or {}
    listeners = static.get("listeners") or []
    clusters = {c.get("name"): c for c in static.get("clusters") or []}
    if not listeners:
        problems.append("envoy: no listeners")
    for listener in listeners:
        sa = ((listener.get("address") or {}).get("socket_address") or {})
        if not isinstance(sa.get("port_value"), int):
            problems.append("envoy: listener %s has no port"
                            % listener.get("name"))
        elif container_ports_ is not None and \
                sa["port_value"] not in container_ports_:
            problems.append("envoy: listener %s port %s is not a port of the "
                            "Envoy container" % (listener.get("name"),
                                                 sa["port_value"]))
        for chain in listener.get("filter_chains") or []:
            for f in chain.get("filters") or []:
                if f.get("name") != HCM:
                    continue
                hcm = f.get("typed_config") or {}
                if hcm.get("@type") != HCM_TYPE:
                    problems.append("envoy: listener %s: HCM @type %r"
                                    % (listener.get("name"), hcm.get("@type")))
                filters = hcm.get("http_filters") or []
                if not filters or (filters[-1].get("typed_config") or {}) \
                        .get("@type") != ROUTER_TYPE:
                    problems.append("envoy: listener %s: the last HTTP filter "
                                    "must be the router"
                                    % listener.get("name"))
    for lname, _, _, r in envoy_routes(config):
        target = (r.get("route") or {}).get("cluster")
        if r.get("route") is not None and target not in clusters:
            problems.append("envoy: listener %s routes to cluster %r, which "
                            "does not exist" % (lname, target))
        if r.get("route") is None and r.get("direct_response") is None:
            problems.append("envoy: listener %s: a route with no action"
                            % lname)
    for name, c in clusters.items():
        if (c.get("load_assignment") or {}).get("cluster_name") != name:
            problems.append("envoy: cluster %s: load_assignment.cluster_name "
                            "must be its name" % name)
        if duration_s(c.get("connect_timeout")) is None:
            problems.append("envoy: cluster %s: no connect_timeout" % name)

    backends = [n for n, c in clusters.items()
                if any(a == backend_host for a, _ in cluster_addresses(c))]
    if len(backends) != 1:
        problems.append("envoy: %d clusters have the address %s, expected 1"
                        % (len(backends), backend_host))
        return problems
    name = backends[0]
    c = clusters[name]
    for address, port in cluster_addresses(c):
        if port != backend_port:
            problems.append("envoy: cluster %s: port %r, the Service's grpc "
                            "port is %s" % (name, port, backend_port))
    if c.get("type") != "STRICT_DNS":
        problems.append("envoy: cluster %s: type %r; STRICT_DNS makes every "
                        "pod address a host" % (name, c.get("type")))
    if c.get("lb_policy") != "RING_HASH":
        problems.append("envoy: cluster %s: lb_policy %r, not RING_HASH"
                        % (name, c.get("lb_policy")))
    ring = c.get("ring_hash_lb_config")
    if not isinstance(ring, dict):
        problems.append("envoy: cluster %s: no ring_hash_lb_config" % name)
    elif int(ring.get("minimum_ring_size", 1024)) > \
            int(ring.get("maximum_ring_size", 8388608)):
        problems.append("envoy: cluster %s: ring minimum above maximum" % name)
    options = (c.get("typed_extension_protocol_options") or {}).get(
        UPSTREAM_HTTP) or {}
    if options.get("@type") != "type.googleapis.com/" + UPSTREAM_HTTP or \
            not isinstance((options.get("explicit_http_config") or {})
                           .get("http2_protocol_options"), dict):
        problems.append("envoy: cluster %s: no HTTP/2 upstream (%s "
                        "explicit_http_config.http2_protocol_options)"
                        % (name, UPSTREAM_HTTP))
    checks = c.get("health_checks") or []
    grpc_checks = [h for h in checks if "grpc_health_check" in h]
    if not grpc_checks:
        problems.append("envoy: cluster %s: no grpc_health_check" % name)
    for h in checks:
        for field in ("timeout", "interval"):
            if duration_s(h.get(field)) is None:
                problems.append("envoy: cluster %s: health check needs %s"
                                % (name, field))
        for field in ("unhealthy_threshold", "healthy_threshold"):
            if not isinstance(h.get(field), int):
                problems.append("envoy: cluster %s: health check needs %s"
                                % (name, field))

    routes = [(lname, hcm, r) for lname, _, hcm, r in envoy_routes(config)
              if (r.get("route") or {}).get("cluster") == name]
    if not routes:
        problems.append("envoy: no route to cluster %s" % name)
    for lname, hcm, r in routes:
        where = "envoy: listener %s, route to %s" % (lname, name)
        headers = [(h.get("header") or {}).get("header_name")
                   for h in (r["route"].get("hash_policy") or [])]
        if SESSION_HEADER not in headers:
            problems.append("%s: no hash_policy on header %s"
                            % (where, SESSION_HEADER))
        if duration_s(r["route"].get("timeout")) != 0:
            problems.append("%s: timeout %r; streams need 0s (no timeout; "
                            "the default 15 s ends them)"
                            % (where, r["route"].get("timeout")))
        match = r.get("match") or {}
        if match.get("prefix") != "/":
            problems.append("%s: should match every gRPC path (prefix /)"
                            % where)
        if hcm.get("codec_type") not in ("AUTO", "HTTP2"):
            problems.append("%s: codec_type %r" % (where,
                                                   hcm.get("codec_type")))
        if hcm.get("codec_type") == "AUTO" and \
                not isinstance(hcm.get("http2_protocol_options"), dict):
            problems.append("%s: no http2_protocol_options" % where)
        idle = duration_s(hcm.get("stream_idle_timeout"))
        if idle is None or (idle != 0 and idle < 3600):
            problems.append("%s: stream_idle_timeout %r; long-lived streams "
                            "need 0s or hours (the default is 5 minutes)"
                            % (where, hcm.get("stream_idle_timeout")))
    return problems


# --------------------------------------------------------------------------
# diverlinkd's config (server/config.proto, protobuf text format).

_CONFIG_MODULE = {}


def config_module(repo):
    """server/config.proto compiled for this Python, imported (cached).

    `python3 -m grpc_tools.protoc` first (Debian python3-grpc-tools, the
    same generator tests/e2e/e2e_test.py uses), then the system protoc."""
    if repo in _CONFIG_MODULE:
        return _CONFIG_MODULE[repo]
    out = tempfile.mkdtemp(prefix="diverlink-config-proto-")
    atexit.register(shutil.rmtree, out, ignore_errors=True)
    common = ["-I" + repo, "-I" + SYSTEM_PROTO_INCLUDE, "--python_out=" + out,
              os.path.join(repo, CONFIG_PROTO)]
    failures = []
    for command in ([sys.executable, "-m", "grpc_tools.protoc"] + common,
                    ["protoc"] + common):
        try:
            run = subprocess.run(command, capture_output=True, text=True,
                                 timeout=60, check=False)
        except (OSError, subprocess.TimeoutExpired) as error:
            failures.append("%s: %s" % (command[0], error))
            continue
        generated = os.path.join(out, "server", "config_pb2.py")
        if run.returncode != 0 or not os.path.isfile(generated):
            failures.append("%s: exit %d: %s" % (" ".join(command[:3]),
                                                 run.returncode,
                                                 run.stderr.strip()))
            continue
        spec = importlib.util.spec_from_file_location(
            "diverlink_static_check_config_pb2", generated)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        _CONFIG_MODULE[repo] = module
        return module
    raise RuntimeError("cannot compile %s:\n  %s"
                       % (CONFIG_PROTO, "\n  ".join(failures)))


def check_server_config(text, config_class, where, grpc_port=None,
                        metrics_port=None, log_format=None):
    """(problems, parsed ServerConfig or None) of a diverlinkd config.

    It must parse; listen on grpc_port; serve metrics on metrics_port; use
    log_format when given; and listen on a non-loopback TCP address only with
    tls or allow_insecure_remote (what the server itself enforces)."""
    from google.protobuf import text_format  # python3-protobuf
    config = config_class()
    try:
        text_format.Parse(text, config)
    except text_format.ParseError as error:
        return ["%s: does not parse as %s: %s"
                % (where, config_class.DESCRIPTOR.full_name, error)], None
    problems = []
    fields = config_class.DESCRIPTOR.fields_by_name
    for field in ("metrics_listen", "log_format"):
        if field not in fields:
            problems.append("%s: server/config.proto has no field %s"
                            % (where, field))
    if not config.listen:
        problems.append("%s: no listen address" % where)
    ports = set()
    for address in config.listen:
        if address.startswith("unix:"):
            continue
        parsed = split_host_port(address)
        if parsed is None:
            problems.append("%s: listen %r is not host:port" % (where,
                                                                address))
            continue
        host, port = parsed
        ports.add(port)
        if not is_loopback(host) and not config.HasField("tls") and \
                not config.allow_insecure_remote:
            problems.append("%s: plaintext on non-loopback %s needs tls or "
                            "allow_insecure_remote (the server refuses it)"
                            % (where, address))
    if config.HasField("tls") and not (config.tls.cert_file and
                                       config.tls.key_file):
        problems.append("%s: tls needs cert_file and key_file" % where)
    if grpc_port is not None and grpc_port not in ports:
        problems.append("%s: listens on ports %s, not %s"
                        % (where, sorted(ports), grpc_port))
    if "metrics_listen" in fields and metrics_port is not None:
        parsed = split_host_port(getattr(config, "metrics_listen"))
        if parsed is None or parsed[1] != metrics_port:
            problems.append("%s: metrics_listen %r, expected host:%s"
                            % (where, getattr(config, "metrics_listen"),
                               metrics_port))
    if "log_format" in fields:
        value = getattr(config, "log_format")
        if value not in ("", "text", "json"):
            problems.append("%s: log_format %r" % (where, value))
        if log_format is not None and value != log_format:
            problems.append("%s: log_format %r, expected %r"
                            % (where, value, log_format))
    return problems, config


def shutdown_grace_s(config):
    if config.HasField("shutdown_grace"):
        grace = config.shutdown_grace
        return grace.seconds + grace.nanos / 1e9
    return DEFAULT_SHUTDOWN_GRACE_S


# --------------------------------------------------------------------------
# Dockerfile.

class Instruction:
    def __init__(self, keyword, args, line):
        self.keyword, self.args, self.line = keyword, args, line

    def __repr__(self):
        return "%s %s (line %d)" % (self.keyword, self.args, self.line)


def parse_dockerfile(text):
    """[Instruction]: keyword upper-cased, arguments with line continuations
    joined and comment lines inside them dropped (Docker's rules). Honours
    an `# escape=` parser directive; heredocs are not supported."""
    escape = "\\"
    lines = text.splitlines()
    for raw in lines:
        m = re.match(r"^#\s*([a-zA-Z]+)\s*=\s*(\S+)\s*$", raw)
        if not m:
            break
        if m.group(1).lower() == "escape":
            escape = m.group(2)
    instructions = []
    current, start = None, 0
    for number, raw in enumerate(lines, 1):
        stripped = raw.strip()
        if stripped.startswith("#"):
            continue  # A comment, also inside a continued instruction.
        if current is None:
            if not stripped:
                continue
            current, start = "", number
        elif not stripped:
            continue  # An empty line inside a continuation.
        line = raw.rstrip()
        if line.endswith(escape):
            # Docker drops the escape and the newline, nothing else.
            current += line[:-len(escape)]
            continue
        current += line
        keyword, _, args = current.strip().partition(" ")
        instructions.append(Instruction(keyword.upper(), args.strip(), start))
        current = None
    if current is not None:
        keyword, _, args = current.strip().partition(" ")
        instructions.append(Instruction(keyword.upper(), args.strip(), start))
    return instructions


def command_argv(args):
    """(argv, exec form?) of a RUN/CMD/ENTRYPOINT argument string."""
    if args.startswith("["):
        try:
            argv = json.loads(args)
            if isinstance(argv, list) and all(isinstance(a, str)
                                              for a in argv):
                return argv, True
        except ValueError:
            pass
    return ["/bin/sh", "-c", args], False


def split_flags(args):
    """({flag: value}, rest) of "--from=x --chown=y rest"."""
    flags = {}
    words = args.split()
    while words and words[0].startswith("--"):
        key, _, value = words.pop(0)[2:].partition("=")
        flags[key] = value
    return flags, " ".join(words)


def copy_paths(args):
    """(flags, sources, destination) of a COPY/ADD."""
    flags, rest = split_flags(args)
    if rest.startswith("["):
        paths = json.loads(rest)
    else:
        paths = shlex.split(rest)
    return flags, paths[:-1], paths[-1] if paths else None


def dockerignore_patterns(text):
    patterns = []
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        exclude = not line.startswith("!")
        pattern = line.lstrip("!").strip().strip("/")
        pattern = os.path.normpath(pattern)
        regex = ""
        i = 0
        while i < len(pattern):
            if pattern.startswith("**", i):
                regex += ".*"
                i += 2
                if pattern.startswith("/", i):
                    regex = regex[:-2] + "(?:.*/)?"
                    i += 1
            elif pattern[i] == "*":
                regex += "[^/]*"
                i += 1
            elif pattern[i] == "?":
                regex += "[^/]"
                i += 1
            else:
                regex += re.escape(pattern[i])
                i += 1
        patterns.append((re.compile("^" + regex + "$"), exclude))
    return patterns


def dockerignored(path, patterns):
    """Whether .dockerignore patterns leave path (relative to the context)
    out of the build context: a pattern matching the path or a folder above
    it; the last matching pattern wins."""
    path = os.path.normpath(path)
    if path == ".":
        return False
    parts = path.split("/")
    prefixes = ["/".join(parts[:i]) for i in range(1, len(parts) + 1)]
    ignored = False
    for regex, exclude in patterns:
        if any(regex.match(p) for p in prefixes):
            ignored = exclude
    return ignored


DEBIAN_12 = re.compile(
    r"^(docker\.io/(library/)?)?debian:(12|bookworm)(-slim)?"
    r"(-\d{8})?(@sha256:[0-9a-f]{64})?$")


def check_dockerfile(text, repo, dockerignore_text=""):
    """(problems, facts) of deploy/docker/Dockerfile.

    facts: "config" (the file diverlinkd's --config names), "config_source"
    (the repository file COPY puts there), "uid" (the runtime user's uid,
    when known), "expose" (ports)."""
    problems, facts = [], {"expose": set()}
    instructions = parse_dockerfile(text)
    args = {}
    stages = []
    for ins in instructions:
        if ins.keyword == "ARG" and not stages:
            name, _, value = ins.args.partition("=")
            args[name.strip()] = value.strip().strip('"')
        elif ins.keyword == "FROM":
            flags, rest = split_flags(ins.args)
            words = rest.split()
            image = re.sub(r"\$\{?(\w+)\}?",
                           lambda m: args.get(m.group(1), m.group(0)),
                           words[0] if words else "")
            name = words[2] if len(words) == 3 and \
                words[1].upper() == "AS" else None
            stages.append({"image": image, "name": name, "ins": [],
                           "line": ins.line})
        elif not stages:
            problems.append("Dockerfile line %d: %s before any FROM"
                            % (ins.line, ins.keyword))
        else:
            stages[-1]["ins"].append(ins)
    if len(stages) < 2:
        problems.append("Dockerfile: %d stage(s); a build and a runtime "
                        "stage expected" % len(stages))
        return problems, facts
    names = {s["name"] for s in stages if s["name"]}
    images = set()
    for s in stages:
        if s["image"] in names:
            continue
        images.add(s["image"])
        if not DEBIAN_12.match(s["image"]):
            problems.append("Dockerfile line %d: FROM %s is not Debian 12"
                            % (s["line"], s["image"]))
    if len(images) > 1:
        problems.append("Dockerfile: stages on different images %s"
                        % sorted(images))

    patterns = dockerignore_patterns(dockerignore_text)

    def runs(stage):
        return [i.args for i in stage["ins"] if i.keyword == "RUN"]

    final = stages[-1]
    copies_from = []
    for ins in final["ins"]:
        if ins.keyword in ("COPY", "ADD"):
            flags, sources, dest = copy_paths(ins.args)
            if "from" in flags:
                copies_from.append((flags["from"], sources, dest))
    build_names = {f for f, _, _ in copies_from}
    build = [s for s in stages[:-1] if s["name"] in build_names]
    if not build:
        problems.append("Dockerfile: the final stage copies from no earlier "
                        "stage")
    prefix = None
    for s in build:
        text_runs = " ".join(runs(s))
        if not re.search(r"bootstrap\.sh\s+build\b", text_runs):
            problems.append("Dockerfile: stage %s does not RUN "
                            "deploy/bootstrap.sh build" % s["name"])
        m = re.search(r"deploy/install\.sh\s+(\S+)", text_runs)
        if not m:
            problems.append("Dockerfile: stage %s does not RUN "
                            "deploy/install.sh PREFIX" % s["name"])
        else:
            prefix = m.group(1).rstrip("/")
            if prefix != INSTALL_PREFIX:
                problems.append("Dockerfile: installs into %s, not %s"
                                % (prefix, INSTALL_PREFIX))
            if not any(f == s["name"] and prefix in [x.rstrip("/")
                                                      for x in src]
                       for f, src, _ in copies_from):
                problems.append("Dockerfile: the final stage does not copy "
                                "%s from stage %s" % (prefix, s["name"]))
    final_runs = " ".join(runs(final))
    if not re.search(r"bootstrap\.sh\s+runtime\b", final_runs):
        problems.append("Dockerfile: the final stage does not RUN "
                        "bootstrap.sh runtime")
    if re.search(r"bootstrap\.sh\s*($|&&|;|\|)", final_runs) or \
            re.search(r"bootstrap\.sh\s+build\b", final_runs):
        problems.append("Dockerfile: the final stage installs the build or "
                        "dev packages")

    copied = {}  # destination -> repository source, final stage
    for s in stages:
        for ins in s["ins"]:
            if ins.keyword not in ("COPY", "ADD"):
                continue
            flags, sources, dest = copy_paths(ins.args)
            if "from" in flags:
                continue
            if not sources:
                problems.append("Dockerfile line %d: %s without a source"
                                % (ins.line, ins.keyword))
            for src in sources:
                if not glob.glob(os.path.join(repo, src)):
                    problems.append("Dockerfile line %d: %s source %s does "
                                    "not exist" % (ins.line, ins.keyword,
                                                   src))
                elif dockerignored(src, patterns):
                    problems.append("Dockerfile line %d: .dockerignore leaves "
                                    "%s out of the context" % (ins.line, src))
                if s is final and os.path.normpath(src) == ".":
                    problems.append("Dockerfile line %d: the final stage "
                                    "copies the whole source" % ins.line)
                if s is final:
                    target = dest
                    if dest.endswith("/"):
                        target = dest + os.path.basename(src)
                    copied[os.path.normpath(target)] = src

    keywords = {}
    for ins in final["ins"]:
        keywords.setdefault(ins.keyword, []).append(ins)
    users = keywords.get("USER")
    if not users:
        problems.append("Dockerfile: the final stage has no USER (runs as "
                        "root)")
    else:
        user = users[-1].args.split(":")[0].strip()
        if user in ("root", "0", ""):
            problems.append("Dockerfile: the final stage runs as %r" % user)
        elif user.isdigit():
            facts["uid"] = int(user)
        else:
            m = re.search(r"useradd\b[^&;]*--uid[= ](\d+)[^&;]*\b%s\b"
                          % re.escape(user), final_runs)
            if m:
                facts["uid"] = int(m.group(1))
    for ins in keywords.get("EXPOSE", []):
        for word in ins.args.split():
            port = word.split("/")[0]
            if port.isdigit():
                facts["expose"].add(int(port))
    for port in (GRPC_PORT, METRICS_PORT):
        if port not in facts["expose"]:
            problems.append("Dockerfile: the final stage does not EXPOSE %d"
                            % port)
    health = keywords.get("HEALTHCHECK")
    if not health:
        problems.append("Dockerfile: no HEALTHCHECK")
    else:
        flags, rest = split_flags(health[-1].args)
        word, _, command = rest.partition(" ")
        argv, _ = command_argv(command.strip())
        joined = " ".join(argv)
        if word.upper() != "CMD" or "diverlink-console" not in joined or \
                "health" not in argv + joined.split():
            problems.append("Dockerfile: HEALTHCHECK %r does not run "
                            "diverlink-console ... health" % rest)
        m = re.search(r"--server=([^\s\"']+)", joined)
        target = split_host_port(m.group(1)) if m else None
        if target is None or not is_loopback(target[0]) or \
                target[1] != GRPC_PORT:
            problems.append("Dockerfile: HEALTHCHECK must ask --server="
                            "127.0.0.1:%d" % GRPC_PORT)
    entry = keywords.get("ENTRYPOINT") or keywords.get("CMD")
    if not entry:
        problems.append("Dockerfile: no ENTRYPOINT or CMD")
    else:
        argv, exec_form = command_argv(entry[-1].args)
        if not exec_form:
            problems.append("Dockerfile: %s in shell form: /bin/sh would get "
                            "SIGTERM, not diverlinkd" % entry[-1].keyword)
        elif os.path.basename(argv[0]) != "diverlinkd":
            problems.append("Dockerfile: %s runs %s, not diverlinkd"
                            % (entry[-1].keyword, argv[0]))
        else:
            if prefix and not argv[0].startswith(prefix + "/"):
                problems.append("Dockerfile: %s is not under the install "
                                "prefix %s" % (argv[0], prefix))
            config = [a.split("=", 1)[1] for a in argv
                      if a.startswith("--config=")]
            if not config:
                problems.append("Dockerfile: diverlinkd gets no --config")
            else:
                facts["config"] = config[-1]
                source = copied.get(os.path.normpath(config[-1]))
                if source is None:
                    problems.append("Dockerfile: --config=%s is no file the "
                                    "final stage copies in" % config[-1])
                else:
                    facts["config_source"] = source
    stop = keywords.get("STOPSIGNAL")
    if stop and stop[-1].args.strip() not in ("SIGTERM", "15", "TERM"):
        problems.append("Dockerfile: STOPSIGNAL %s; diverlinkd drains on "
                        "SIGTERM" % stop[-1].args)
    return problems, facts


def check_dockerignore(text):
    patterns = dockerignore_patterns(text)
    problems = []
    for path in (".git", "build", "build-asan", "build-fuzz/x.o"):
        if not dockerignored(path, patterns):
            problems.append(".dockerignore: does not leave out %s" % path)
    for path in ("deploy/bootstrap.sh", "deploy/install.sh", "CMakeLists.txt",
                 "server/main.cc", "models/diver-compact/model.onnx",
                 "deploy/docker/diverlinkd.textproto"):
        if dockerignored(path, patterns):
            problems.append(".dockerignore: leaves out %s, which the build "
                            "needs" % path)
    return problems


# --------------------------------------------------------------------------
# Grafana.

METRIC_NAME = re.compile(
    r"(?<![A-Za-z0-9_:])((?:diverlink|process)_[a-z0-9_]+)")
STRING_LITERAL = re.compile(r'"(?:[^"\\]|\\.)*"|\'(?:[^\'\\]|\\.)*\'|`[^`]*`')
VARIABLE = re.compile(r"\$\{(\w+)(?::\w+)?\}|\$(\w+)|\[\[(\w+)\]\]")


def panels_of(dashboard):
    """Every panel, rows' nested panels included (rows themselves too)."""
    out = []
    for p in dashboard.get("panels") or []:
        out.append(p)
        out += p.get("panels") or []
    return out


def expr_metrics(expr):
    """[(name as written, base name or None, problem or None)]."""
    out = []
    for raw in METRIC_NAME.findall(STRING_LITERAL.sub('""', expr)):
        if raw in KNOWN_METRICS:
            if KNOWN_METRICS[raw] == "histogram":
                out.append((raw, raw, "histogram %s used without _bucket, "
                            "_sum or _count" % raw))
            else:
                out.append((raw, raw, None))
            continue
        for suffix in HISTOGRAM_SUFFIXES:
            base = raw[:-len(suffix)]
            if raw.endswith(suffix) and KNOWN_METRICS.get(base) == "histogram":
                out.append((raw, base, None))
                break
        else:
            out.append((raw, None, "unknown metric %s" % raw))
    return out


def dashboard_queries(dashboard):
    """[(where, PromQL)] of the panels' targets and the query variables."""
    out = []
    for p in panels_of(dashboard):
        for t in p.get("targets") or []:
            if t.get("expr"):
                out.append(("panel %r" % p.get("title"), t["expr"]))
    for v in (dashboard.get("templating") or {}).get("list") or []:
        if v.get("type") == "query":
            q = v.get("query")
            q = q.get("query") if isinstance(q, dict) else q
            if q:
                out.append(("variable %r" % v.get("name"), q))
    return out


def dashboard_metrics(dashboard):
    """The base metric names the dashboard asks for (unknown ones too)."""
    names = set()
    for _, expr in dashboard_queries(dashboard):
        for raw, base, _ in expr_metrics(expr):
            names.add(base or raw)
    return names


def check_dashboard(dashboard):
    problems = []
    if not isinstance(dashboard, dict):
        return ["dashboard: not a JSON object"]
    for field in ("title", "uid"):
        if not dashboard.get(field):
            problems.append("dashboard: no %s" % field)
    if not isinstance(dashboard.get("schemaVersion"), int) or \
            dashboard["schemaVersion"] < 36:
        problems.append("dashboard: schemaVersion %r"
                        % dashboard.get("schemaVersion"))
    variables = {v.get("name"): v for v in
                 (dashboard.get("templating") or {}).get("list") or []}
    inputs = {i.get("name") for i in dashboard.get("__inputs") or []
              if i.get("type") == "datasource"}
    datasource_vars = {n for n, v in variables.items()
                       if v.get("type") == "datasource" and
                       v.get("query") == "prometheus"}
    if not datasource_vars and not inputs:
        problems.append("dashboard: no Prometheus datasource variable or "
                        "__inputs entry")
    defined = set(variables) | inputs

    def check_refs(where, text):
        for m in VARIABLE.finditer(text):
            name = m.group(1) or m.group(2) or m.group(3)
            if not name.startswith("__") and name not in defined:
                problems.append("dashboard: %s uses undefined $%s"
                                % (where, name))

    panels = [p for p in panels_of(dashboard) if p.get("type") != "row"]
    if not panels:
        problems.append("dashboard: no panels")
    ids = set()
    for p in panels_of(dashboard):
        where = "panel %r" % p.get("title")
        if p.get("id") in ids:
            problems.append("dashboard: %s: id %r used twice"
                            % (where, p.get("id")))
        ids.add(p.get("id"))
        g = p.get("gridPos") or {}
        if not all(isinstance(g.get(k), int) for k in "hwxy") or \
                g["x"] + g["w"] > 24:
            problems.append("dashboard: %s: bad gridPos %r" % (where, g))
    for p in panels:
        where = "panel %r" % p.get("title")
        if not p.get("title"):
            problems.append("dashboard: a panel has no title")
        ds = p.get("datasource") or {}
        uid = ds.get("uid") if isinstance(ds, dict) else ds
        check_refs(where + " datasource", str(uid))
        targets = p.get("targets") or []
        if not targets:
            problems.append("dashboard: %s has no targets" % where)
        refs = [t.get("refId") for t in targets]
        if len(set(refs)) != len(refs) or None in refs:
            problems.append("dashboard: %s: refIds %r" % (where, refs))
        for t in targets:
            if not (t.get("expr") or "").strip():
                problems.append("dashboard: %s: a target without expr"
                                % where)
    for where, expr in dashboard_queries(dashboard):
        check_refs(where, expr)
        found = expr_metrics(expr)
        if not found:
            problems.append("dashboard: %s: no diverlink metric in %r"
                            % (where, expr))
        for _, _, problem in found:
            if problem:
                problems.append("dashboard: %s: %s" % (where, problem))
    missing = set(KNOWN_METRICS) - dashboard_metrics(dashboard)
    if missing:
        problems.append("dashboard: no panel shows %s" % sorted(missing))
    return problems


# --------------------------------------------------------------------------
# Loading the real files, once.

_CACHE = {}


def k8s_folder():
    return repo_path("deploy", "k8s")


def kustomization():
    if "kust" not in _CACHE:
        _CACHE["kust"] = load_yaml_docs(
            os.path.join(k8s_folder(), "kustomization.yaml"))[0]
    return _CACHE["kust"]


def k8s_objects():
    """[(file, object)] of the kustomization's resources."""
    if "objects" not in _CACHE:
        objects = []
        for r in kustomization().get("resources") or []:
            for obj in load_yaml_docs(os.path.join(k8s_folder(), r)):
                objects.append((r, obj))
        _CACHE["objects"] = objects
    return _CACHE["objects"]


def generated_configmaps():
    """{name: {key: text}} of the kustomization's configMapGenerator."""
    out = {}
    for name, files in generator_files(kustomization()).items():
        out[name] = {k: read(os.path.join(k8s_folder(), p))
                     for k, p in files.items()
                     if os.path.isfile(os.path.join(k8s_folder(), p))}
    return out


def dockerfile_text():
    return read(repo_path("deploy", "docker", "Dockerfile"))


def dockerignore_text():
    path = repo_path(".dockerignore")
    return read(path) if os.path.isfile(path) else ""


def docker_facts():
    if "docker" not in _CACHE:
        _CACHE["docker"] = check_dockerfile(
            dockerfile_text(), SETTINGS["repo"], dockerignore_text())
    return _CACHE["docker"]


def image_defaults():
    _, facts = docker_facts()
    return {"diverlinkd": {"config": facts.get("config"),
                           "uid": facts.get("uid")}}


def find(kind, predicate=lambda o: True):
    return [o for _, o in k8s_objects()
            if o.get("kind") == kind and predicate(o)]


def diverlinkd_deployment():
    found = find("Deployment",
                 lambda d: any(is_diverlinkd(c) for c in containers(d)))
    if len(found) != 1:
        raise AssertionError("%d Deployments run diverlinkd, expected 1"
                             % len(found))
    return found[0]


def envoy_deployment():
    found = find("Deployment", lambda d: any(
        image_name(c.get("image")) == "envoy" for c in containers(d)))
    if len(found) != 1:
        raise AssertionError("%d Deployments run Envoy, expected 1"
                             % len(found))
    return found[0]


def backend_service():
    d = diverlinkd_deployment()
    found = find("Service", lambda s: selector_matches(
        (s.get("spec") or {}).get("selector"), pod_labels(d)))
    if len(found) != 1:
        raise AssertionError("%d Services select diverlinkd, expected 1"
                             % len(found))
    return found[0]


def envoy_config():
    """Envoy's bootstrap: the ConfigMap file its --config-path names."""
    d = envoy_deployment()
    c = [c for c in containers(d) if image_name(c.get("image")) == "envoy"][0]
    volumes = {v.get("name"): v for v in pod_spec(d).get("volumes") or []}
    configmaps = generated_configmaps()
    paths = config_paths(c, {})
    if not paths:
        raise AssertionError("the Envoy container names no config file")
    source = mounted_file(paths[0], c, volumes, configmaps)
    if source is None:
        raise AssertionError("no ConfigMap provides Envoy's %s" % paths[0])
    return yaml.safe_load(configmaps[source[0]][source[1]])


def diverlinkd_config_text():
    """The text diverlinkd reads in the cluster (its mounted ConfigMap)."""
    d = diverlinkd_deployment()
    c = [c for c in containers(d) if is_diverlinkd(c)][0]
    volumes = {v.get("name"): v for v in pod_spec(d).get("volumes") or []}
    configmaps = generated_configmaps()
    paths = config_paths(c, image_defaults())
    source = mounted_file(paths[0], c, volumes, configmaps) if paths else None
    if source is None:
        raise AssertionError("no ConfigMap provides diverlinkd's config %s"
                             % paths)
    return configmaps[source[0]][source[1]]


def needs_yaml(test):
    """Fails (not skips) the tests that need python3-yaml without it."""
    def wrapper(self):
        if yaml is None:
            self.fail("python3-yaml is missing (%s): run with Debian's "
                      "/usr/bin/python3" % YAML_IMPORT_ERROR)
        return test(self)
    wrapper.__name__ = test.__name__
    wrapper.__doc__ = test.__doc__
    return wrapper


def problems_message(problems):
    return "\n  " + "\n  ".join(problems)


# --------------------------------------------------------------------------
# The tests of the real files.

class KubernetesTest(unittest.TestCase):

    @needs_yaml
    def test_every_yaml_file_parses(self):
        bad = []
        pattern = os.path.join(k8s_folder(), "**", "*.y*ml")
        for path in sorted(glob.glob(pattern, recursive=True)):
            try:
                load_yaml_docs(path)
            except yaml.YAMLError as error:
                bad.append("%s: %s" % (os.path.relpath(path), error))
        self.assertEqual(bad, [], problems_message(bad))

    @needs_yaml
    def test_kustomization(self):
        problems = check_kustomization(k8s_folder(), kustomization())
        self.assertEqual(problems, [], problems_message(problems))

    @needs_yaml
    def test_objects(self):
        problems = check_objects(k8s_objects(), kustomization()["namespace"],
                                 generated_configmaps(), image_defaults())
        self.assertEqual(problems, [], problems_message(problems))

    @needs_yaml
    def test_backend_service_is_headless_grpc(self):
        """Envoy must see each pod: a headless Service, its grpc port the
        pods' own, with appProtocol grpc."""
        s = backend_service()
        self.assertEqual(s["spec"].get("clusterIP"), "None")
        grpc = [p for p in s["spec"]["ports"] if p.get("name") == "grpc"]
        self.assertEqual(len(grpc), 1)
        self.assertEqual(grpc[0].get("appProtocol"), "grpc")
        d = diverlinkd_deployment()
        ports = container_ports(containers(d)[0])
        self.assertEqual(resolve_port(grpc[0].get("targetPort",
                                                  grpc[0]["port"]), ports),
                         grpc[0]["port"])

    @needs_yaml
    def test_network_policy_admits_envoy_to_grpc(self):
        """The NetworkPolicy must let Envoy in (or nothing works) and must
        keep some pod out of the plaintext port (or it protects nothing)."""
        d = diverlinkd_deployment()
        grpc = container_ports(containers(d)[0])["grpc"]
        policies = find("NetworkPolicy")
        self.assertTrue(policies, "no NetworkPolicy guards diverlinkd")
        self.assertTrue(admitted_from(policies, pod_labels(d), grpc,
                                      pod_labels(envoy_deployment())),
                        "Envoy's pods may not reach diverlinkd:%d" % grpc)
        self.assertFalse(admitted_from(policies, pod_labels(d), grpc,
                                       {"app": "anything-else"}),
                         "any pod may reach diverlinkd:%d" % grpc)

    @needs_yaml
    def test_prometheus_annotations_name_the_metrics_port(self):
        d = diverlinkd_deployment()
        annotations = d["spec"]["template"]["metadata"].get(
            "annotations") or {}
        ports = container_ports(containers(d)[0])
        self.assertEqual(annotations.get("prometheus.io/scrape"), "true")
        self.assertEqual(resolve_port(annotations.get("prometheus.io/port"),
                                      ports), ports.get("metrics"))
        self.assertEqual(annotations.get("prometheus.io/path"), "/metrics")

    @needs_yaml
    def test_envoy_service_targets_the_grpc_listener(self):
        e = envoy_deployment()
        lb = find("Service", lambda s: s["spec"].get("type") == "LoadBalancer")
        self.assertEqual(len(lb), 1, "one LoadBalancer Service expected")
        self.assertTrue(selector_matches(lb[0]["spec"]["selector"],
                                         pod_labels(e)))
        routes = envoy_routes(envoy_config())
        grpc_listener_ports = {port for _, port, _, r in routes
                               if (r.get("route") or {}).get("cluster") ==
                               "diverlinkd"}
        ports = container_ports(containers(e)[0])
        targets = {resolve_port(p.get("targetPort", p["port"]), ports)
                   for p in lb[0]["spec"]["ports"]}
        self.assertEqual(targets, grpc_listener_ports)


class EnvoyTest(unittest.TestCase):

    @needs_yaml
    def test_envoy_config(self):
        s = backend_service()
        grpc = [p for p in s["spec"]["ports"] if p.get("name") == "grpc"][0]
        host = "%s.%s.svc.cluster.local" % (s["metadata"]["name"],
                                            kustomization()["namespace"])
        e = envoy_deployment()
        ports = {p["containerPort"] for c in containers(e)
                 for p in c.get("ports") or []}
        problems = check_envoy(envoy_config(), host, grpc["port"], ports)
        self.assertEqual(problems, [], problems_message(problems))


class ServerConfigTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.module = config_module(SETTINGS["repo"])

    @needs_yaml
    def test_cluster_config(self):
        """What the pods read: parses, listens and serves metrics on the
        ports the Deployment exposes, logs JSON, and drains within the
        termination grace period."""
        d = diverlinkd_deployment()
        ports = container_ports(containers(d)[0])
        text = diverlinkd_config_text()
        self.assertEqual(text, read(os.path.join(k8s_folder(),
                                                 "diverlinkd.textproto")))
        problems, config = check_server_config(
            text, self.module.ServerConfig, "deploy/k8s/diverlinkd.textproto",
            grpc_port=ports.get("grpc"), metrics_port=ports.get("metrics"),
            log_format="json")
        self.assertEqual(problems, [], problems_message(problems))
        grace = pod_spec(d).get("terminationGracePeriodSeconds", 30)
        self.assertGreater(grace, shutdown_grace_s(config) + 5,
                           "terminationGracePeriodSeconds must exceed "
                           "shutdown_grace with room to exit")

    def test_container_config(self):
        """The file the image's ENTRYPOINT names."""
        _, facts = docker_facts()
        self.assertEqual(facts.get("config_source"),
                         "deploy/docker/diverlinkd.textproto")
        path = repo_path(facts["config_source"])
        problems, _ = check_server_config(
            read(path), self.module.ServerConfig, facts["config_source"],
            grpc_port=GRPC_PORT, metrics_port=METRICS_PORT)
        self.assertEqual(problems, [], problems_message(problems))

    def test_example_config_still_parses(self):
        """config/diverlinkd.textproto, the installed default."""
        problems, _ = check_server_config(
            read(repo_path("config", "diverlinkd.textproto")),
            self.module.ServerConfig, "config/diverlinkd.textproto")
        problems = [p for p in problems if "has no field" not in p]
        self.assertEqual(problems, [], problems_message(problems))


class DockerTest(unittest.TestCase):

    def test_dockerfile(self):
        problems, facts = docker_facts()
        self.assertEqual(problems, [], problems_message(problems))
        self.assertEqual(facts.get("uid"), 10001)

    def test_dockerignore(self):
        self.assertTrue(os.path.isfile(repo_path(".dockerignore")))
        problems = check_dockerignore(dockerignore_text())
        self.assertEqual(problems, [], problems_message(problems))

    def test_parser_joins_continuations_and_drops_comments(self):
        ins = parse_dockerfile(
            "# syntax=docker/dockerfile:1\n"
            "FROM debian:12 AS build\n"
            "RUN a \\\n"
            "    # a comment inside\n"
            "\n"
            " && b\n"
            "ENTRYPOINT [\"/x\"]\n")
        self.assertEqual([(i.keyword, i.args, i.line) for i in ins],
                         [("FROM", "debian:12 AS build", 2),
                          ("RUN", "a  && b", 3),
                          ("ENTRYPOINT", "[\"/x\"]", 7)])


class DashboardTest(unittest.TestCase):

    def load(self):
        with open(repo_path("deploy", "grafana", "diverlink-dashboard.json"),
                  encoding="utf-8") as f:
            return json.load(f)

    def test_dashboard(self):
        problems = check_dashboard(self.load())
        self.assertEqual(problems, [], problems_message(problems))

    def test_metric_names(self):
        self.assertEqual(dashboard_metrics(self.load()), set(KNOWN_METRICS))


class FilesTest(unittest.TestCase):

    def test_spdx_lines(self):
        paths = [repo_path(".dockerignore"), repo_path("docs", "deploy.md"),
                 repo_path("deploy", "docker", "Dockerfile")]
        for folder in ("deploy/docker", "deploy/k8s", "deploy/grafana",
                       "tests/deploy"):
            paths += glob.glob(repo_path(folder, "*"))
        missing = []
        for path in sorted(set(paths)):
            if path.endswith(".json") or os.path.isdir(path):
                continue  # JSON has no comments.
            with open(path, encoding="utf-8") as f:
                head = f.read(400)
            if SPDX not in head:
                missing.append(os.path.relpath(path, SETTINGS["repo"]))
        self.assertEqual(missing, [], "no SPDX line: %s" % missing)

    def test_docs_sections(self):
        text = read(repo_path("docs", "deploy.md"))
        for heading in ("## Container", "## Cluster"):
            self.assertIn(heading, text)
        self.assertIn("kubectl apply -k deploy/k8s", text)


# --------------------------------------------------------------------------
# The validators must fail on broken copies of the real files.

class NegativeTest(unittest.TestCase):

    def assertFinds(self, problems, fragment):
        self.assertTrue(any(fragment in p for p in problems),
                        "expected a problem about %r, got %s"
                        % (fragment, problems))

    def envoy(self):
        return envoy_config()

    def check_envoy(self, config):
        s = backend_service()
        host = "%s.%s.svc.cluster.local" % (s["metadata"]["name"],
                                            kustomization()["namespace"])
        return check_envoy(config, host, GRPC_PORT)

    def backend(self, config):
        return [c for c in config["static_resources"]["clusters"]
                if c["name"] == "diverlinkd"][0]

    def grpc_route(self, config):
        return [r for _, _, _, r in envoy_routes(config)
                if (r.get("route") or {}).get("cluster") == "diverlinkd"][0]

    @needs_yaml
    def test_envoy_without_hash_policy(self):
        config = copy.deepcopy(self.envoy())
        del self.grpc_route(config)["route"]["hash_policy"]
        self.assertFinds(self.check_envoy(config), "hash_policy")

    @needs_yaml
    def test_envoy_with_round_robin(self):
        config = copy.deepcopy(self.envoy())
        self.backend(config)["lb_policy"] = "ROUND_ROBIN"
        self.assertFinds(self.check_envoy(config), "RING_HASH")

    @needs_yaml
    def test_envoy_with_default_route_timeout(self):
        config = copy.deepcopy(self.envoy())
        del self.grpc_route(config)["route"]["timeout"]
        self.assertFinds(self.check_envoy(config), "timeout")

    @needs_yaml
    def test_envoy_route_to_missing_cluster(self):
        config = copy.deepcopy(self.envoy())
        self.grpc_route(config)["route"]["cluster"] = "diverlink"
        problems = self.check_envoy(config)
        self.assertFinds(problems, "does not exist")
        self.assertFinds(problems, "no route to cluster")

    @needs_yaml
    def test_envoy_without_http2_or_health_check(self):
        config = copy.deepcopy(self.envoy())
        del self.backend(config)["typed_extension_protocol_options"]
        del self.backend(config)["health_checks"]
        problems = self.check_envoy(config)
        self.assertFinds(problems, "HTTP/2")
        self.assertFinds(problems, "grpc_health_check")

    @needs_yaml
    def test_envoy_wrong_port_or_namespace(self):
        config = copy.deepcopy(self.envoy())
        self.assertFinds(check_envoy(config, "diverlinkd.default.svc."
                                     "cluster.local", GRPC_PORT),
                         "clusters have the address")
        self.assertFinds(check_envoy(config, "diverlinkd.diverlink.svc."
                                     "cluster.local", 50052),
                         "the Service's grpc port is 50052")

    def mutated(self, change):
        """check_objects of the real objects after change(objects)."""
        objects = copy.deepcopy(k8s_objects())
        change([o for _, o in objects])
        return check_objects(objects, kustomization()["namespace"],
                             generated_configmaps(), image_defaults())

    @staticmethod
    def first(objects, kind, name=None):
        return [o for o in objects if o["kind"] == kind and
                (name is None or o["metadata"]["name"] == name)][0]

    @needs_yaml
    def test_deployment_without_probes(self):
        def change(objects):
            c = self.first(objects, "Deployment", "diverlinkd")
            c = c["spec"]["template"]["spec"]["containers"][0]
            del c["readinessProbe"], c["livenessProbe"]
        problems = self.mutated(change)
        self.assertFinds(problems, "no readinessProbe")
        self.assertFinds(problems, "no livenessProbe")

    @needs_yaml
    def test_deployment_probing_a_closed_port(self):
        def change(objects):
            c = self.first(objects, "Deployment", "diverlinkd")
            c = c["spec"]["template"]["spec"]["containers"][0]
            c["readinessProbe"]["grpc"]["port"] = 50052
        self.assertFinds(self.mutated(change), "readinessProbe")

    @needs_yaml
    def test_deployment_selector_mismatch(self):
        def change(objects):
            d = self.first(objects, "Deployment", "diverlinkd")
            d["spec"]["selector"]["matchLabels"] = {"app": "other"}
        self.assertFinds(self.mutated(change), "selector does not match")

    @needs_yaml
    def test_service_target_port_missing(self):
        def change(objects):
            s = self.first(objects, "Service", "diverlinkd")
            s["spec"]["ports"][0]["targetPort"] = "grcp"
        self.assertFinds(self.mutated(change), "targets 'grcp'")

    @needs_yaml
    def test_hpa_naming_a_missing_deployment(self):
        def change(objects):
            h = self.first(objects, "HorizontalPodAutoscaler")
            h["spec"]["scaleTargetRef"]["name"] = "diverlink"
        self.assertFinds(self.mutated(change), "scaleTargetRef")

    @needs_yaml
    def test_replicas_beside_an_hpa(self):
        def change(objects):
            self.first(objects, "Deployment", "diverlinkd")["spec"][
                "replicas"] = 2
        self.assertFinds(self.mutated(change), "sets replicas")

    @needs_yaml
    def test_pdb_selecting_nothing(self):
        def change(objects):
            p = self.first(objects, "PodDisruptionBudget", "diverlinkd")
            p["spec"]["selector"]["matchLabels"] = {"app": "diverlink"}
        self.assertFinds(self.mutated(change), "matches no Deployment")

    @needs_yaml
    def test_volume_naming_a_missing_configmap(self):
        def change(objects):
            d = self.first(objects, "Deployment", "diverlinkd")
            for v in d["spec"]["template"]["spec"]["volumes"]:
                if "configMap" in v:
                    v["configMap"]["name"] = "diverlinkd-conf"
        problems = self.mutated(change)
        self.assertFinds(problems, "neither generated nor defined")
        self.assertFinds(problems, "which no ConfigMap volume provides")

    @needs_yaml
    def test_network_policy_without_envoy(self):
        objects = copy.deepcopy([o for _, o in k8s_objects()])
        np = self.first(objects, "NetworkPolicy")
        np["spec"]["ingress"][0]["from"][0]["podSelector"]["matchLabels"] = {
            "app.kubernetes.io/name": "envoy-proxy"}
        d = diverlinkd_deployment()
        self.assertFalse(admitted_from([np], pod_labels(d), GRPC_PORT,
                                       pod_labels(envoy_deployment())))

    @needs_yaml
    def test_kustomization_naming_a_missing_file(self):
        k = copy.deepcopy(kustomization())
        k["resources"].append("service-monitor.yaml")
        k["configMapGenerator"][0]["files"] = ["diverlink.textproto"]
        problems = check_kustomization(k8s_folder(), k)
        self.assertFinds(problems, "service-monitor.yaml does not exist")
        self.assertFinds(problems, "diverlink.textproto does not exist")
        self.assertFinds(problems, "diverlinkd.textproto is neither")

    def test_dockerfile_mistakes(self):
        text = dockerfile_text()
        repo = SETTINGS["repo"]
        cases = [
            (re.sub(r"(?m)^USER .*$", "USER root", text), "runs as 'root'"),
            (re.sub(r"(?m)^HEALTHCHECK(.|\n)*?health\"\]\n", "", text),
             "no HEALTHCHECK"),
            (text.replace("bootstrap.sh runtime", "bootstrap.sh"),
             "bootstrap.sh runtime"),
            (text.replace("deploy/bootstrap.sh build",
                          "deploy/bootstrap.sh"), "bootstrap.sh build"),
            (text.replace("COPY deploy/docker/diverlinkd.textproto",
                          "COPY deploy/docker/diverlink.textproto"),
             "does not exist"),
            (re.sub(r"(?m)^ENTRYPOINT .*$",
                    "ENTRYPOINT /opt/diverlink/bin/diverlinkd", text),
             "shell form"),
            (re.sub(r"(?m)^EXPOSE .*$", "EXPOSE 9464", text), "EXPOSE 50051"),
            (text.replace("debian:12-slim AS runtime",
                          "ubuntu:22.04 AS runtime"),
             "not Debian 12"),
        ]
        for mutated, fragment in cases:
            self.assertNotEqual(mutated, text, fragment)
            problems, _ = check_dockerfile(mutated, repo, dockerignore_text())
            self.assertFinds(problems, fragment)
        problems, _ = check_dockerfile(text, repo, dockerignore_text() +
                                       "\ndeploy\n")
        self.assertFinds(problems, "leaves deploy/bootstrap.sh out")
        self.assertFinds(check_dockerignore("build\n"), "does not leave out "
                         ".git")

    def test_insecure_config(self):
        module = config_module(SETTINGS["repo"])
        problems, _ = check_server_config('listen: "0.0.0.0:50051"',
                                          module.ServerConfig, "x")
        self.assertFinds(problems, "allow_insecure_remote")
        problems, _ = check_server_config('listen: "127.0.0.1:50051"',
                                          module.ServerConfig, "x")
        self.assertEqual([p for p in problems if "has no field" not in p], [])
        problems, _ = check_server_config('listen: "0.0.0.0:50051" port: 1',
                                          module.ServerConfig, "x")
        self.assertFinds(problems, "does not parse")

    def test_dashboard_mistakes(self):
        with open(repo_path("deploy", "grafana", "diverlink-dashboard.json"),
                  encoding="utf-8") as f:
            dashboard = json.load(f)
        panel = [p for p in panels_of(dashboard) if p.get("targets")][0]
        for expr, fragment in [
                ("rate(diverlink_frames_total[5m])", "unknown metric "
                 "diverlink_frames_total"),
                ("diverlink_stage_duration_seconds", "without _bucket"),
                ("rate(diverlink_sessions_bucket[5m])", "unknown metric"),
                ("sum(diverlink_sessions{instance=~\"$node\"})",
                 "undefined $node")]:
            broken = copy.deepcopy(dashboard)
            target = [p for p in panels_of(broken)
                      if p.get("id") == panel["id"]][0]["targets"][0]
            target["expr"] = expr
            self.assertFinds(check_dashboard(broken), fragment)
        # A metric name inside a label value is no metric.
        self.assertEqual(expr_metrics('up{job="diverlink_nothing"}'), [])


def main():
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--repo", default=REPO_DEFAULT)
    parser.add_argument("--list_dashboard_metrics", action="store_true")
    args, rest = parser.parse_known_args()
    SETTINGS["repo"] = os.path.abspath(args.repo)
    if args.list_dashboard_metrics:
        with open(repo_path("deploy", "grafana", "diverlink-dashboard.json"),
                  encoding="utf-8") as f:
            for name in sorted(dashboard_metrics(json.load(f))):
                print(name)
        return 0
    unittest.main(argv=[sys.argv[0]] + rest)
    return 0


if __name__ == "__main__":
    sys.exit(main())
