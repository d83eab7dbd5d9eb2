#!/usr/bin/env python3
"""Renders Paintbrush's Kubernetes manifests (k8s/) and checks that they fit together.

    check_manifests.py --binary build/paintbrush --shared ../shared [--k8s DIR] [--self-test]

For each kustomization (base, overlays/cpu, overlays/gpu, batch, monitoring, and both overlays
with the optional components/tls applied on top):
  * `kubectl kustomize` renders it;
  * every object validates against the vendored Kubernetes 1.32 schemas, strict
    (../shared/k8s-schemas/validate.py, unknown kinds fail);
  * wiring: Service selectors pick the pods of exactly one workload, Service targetPorts and
    probe ports are declared containerPorts, the processes listen on the ports the pods declare,
    peer addresses (--stage1, --stage2, --renderers) name headless Services whose pods run the
    right process, every flag in a container's command line is in `paintbrush <cmd> --help`,
    `paintbrush edit` command lines (each Job index) pass `--print-config` with their mounted
    config files, $(VAR)/${VAR} references are defined, ConfigMap/PVC/ServiceAccount references
    exist, HPAs target a Deployment that leaves replicas to them and scale on a metric the
    adapter rules derive from a series the scorer really exports, PDBs and NetworkPolicies
    select existing pods;
  * TLS (components/tls): a client of a TLS server trusts a CA (--tls-ca), a client of a server
    that wants client certificates has one, certificate, key and token files are in mounted
    Secrets, and TLS servers have no kubelet gRPC probes (those speak plaintext) but a readiness
    probe that runs `paintbrush health`;
  * exec probes run the image's `paintbrush health` with flags its --help lists, on the
    container's own gRPC port, for a health name the server reports, speaking the server's TLS
    with mounted certificates and a --tls-server-name of a Service that selects the pod, within
    the probe's timeoutSeconds, and use only variables the kubelet or their shell can expand;
  * the network policies allow exactly the intended paths (coordinator -> renderer and scorer
    gRPC, batch edits -> scorer gRPC, Prometheus -> metrics, anyone -> coordinator gRPC);
  * pods meet the restricted Pod Security Standard, run as the Dockerfile's uid and have
    requests and limits; the Dockerfile's runtime stage installs every library the binary needs.

--self-test mutates a copy of the manifests in several ways and fails unless each mutation is
reported, so this checker itself can fail.

Exit status: 0 all good, 1 problems (each printed as "FAIL ..."), 77 skipped (a tool is missing).
"""

import argparse
import atexit
import concurrent.futures
import glob
import hashlib
import importlib.util
import json
import math
import os
import re
import select
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request

try:  # Debian: python3-yaml; without it the check is skipped
    import yaml
except ImportError:
    yaml = None

SKIP = 77
# An overlay with components applied on top of it, rendered through a temporary kustomization:
# name -> (overlay, components), all relative to k8s/.
COMPOSED = {
    "overlays/cpu+components/tls": ("overlays/cpu", ["components/tls"]),
    "overlays/gpu+components/tls": ("overlays/gpu", ["components/tls"]),
}
TREES = ["base", "overlays/cpu", "overlays/gpu", "batch", "monitoring"] + list(COMPOSED)
# The batch Job runs next to a deployed stack; its peers are checked against this tree.
BATCH_COMPANION = "overlays/cpu"
WORKLOAD_KINDS = {"Deployment", "StatefulSet", "DaemonSet", "Job"}
SERVER_COMMANDS = {"scorer", "renderer", "coordinator"}
# Which process each address flag must reach: flag -> (subcommand, required flag=value or None).
PEER_FLAGS = {
    "stage1": ("scorer", ("stage", "1")),
    "stage2": ("scorer", ("stage", "2")),
    "renderers": ("renderer", None),
}
SHELLS = {"sh", "bash", "dash"}
PROBE_KINDS = ("startupProbe", "readinessProbe", "livenessProbe")
# The grpc.health.v1 names each server reports besides "" (the whole server).
HEALTH_SERVICES = {"scorer": "paintbrush.v1.Scorer", "renderer": "paintbrush.v1.Renderer",
                   "coordinator": "paintbrush.v1.EditService"}
LOOPBACK_HOSTS = {"127.0.0.1", "localhost", "[::1]"}
# Flags naming a certificate, key or token file: they belong in a mounted Secret.
SECRET_FILE_FLAGS = {"tls-cert", "tls-key", "tls-client-ca", "tls-ca", "tls-client-cert",
                     "tls-client-key", "token-file"}
# Libraries of debian:bookworm-slim itself (Essential or apt's own dependencies).
BASE_IMAGE_PACKAGES = {"libc6", "libc6-i386", "libstdc++6", "libgcc-s1", "zlib1g"}
PROMETHEUS = {"namespace": "monitoring", "labels": {"app.kubernetes.io/name": "prometheus"}}


# --- small helpers ---------------------------------------------------------------------------
class Problems:
    """Collects one line per problem, prefixed with where it was found."""

    def __init__(self):
        self.lines = []

    def add(self, where, message):
        self.lines.append("%s: %s" % (where, message))


def describe(obj):
    return "%s/%s" % (obj.get("kind"), obj.get("metadata", {}).get("name"))


def quantity(text):
    """Kubernetes quantity -> float in base units (cores, bytes)."""
    text = str(text).strip()
    suffixes = {"Ki": 2**10, "Mi": 2**20, "Gi": 2**30, "Ti": 2**40, "m": 1e-3, "k": 1e3, "M": 1e6,
                "G": 1e9, "T": 1e12}
    for suffix, factor in suffixes.items():
        if text.endswith(suffix):
            return float(text[: -len(suffix)]) * factor
    return float(text)


def selector_matches(selector, labels):
    """A LabelSelector (matchLabels/matchExpressions) or a plain map, against labels."""
    if selector is None:
        return False
    if "matchLabels" not in selector and "matchExpressions" not in selector:
        selector = {"matchLabels": selector}
    for key, value in (selector.get("matchLabels") or {}).items():
        if labels.get(key) != value:
            return False
    for expr in selector.get("matchExpressions") or []:
        key, op, values = expr["key"], expr["operator"], expr.get("values") or []
        if op == "In" and labels.get(key) not in values:
            return False
        if op == "NotIn" and key in labels and labels[key] in values:
            return False
        if op == "Exists" and key not in labels:
            return False
        if op == "DoesNotExist" and key in labels:
            return False
    return True


def k8s_vars(text):
    """$(VAR) references Kubernetes expands in command, args and env values ($$ escapes)."""
    return re.findall(r"(?<!\$)\$\(([A-Za-z_][A-Za-z0-9_]*)\)", text)


def expand_k8s(text, env):
    return re.sub(r"(?<!\$)\$\(([A-Za-z_][A-Za-z0-9_]*)\)",
                  lambda m: env.get(m.group(1), m.group(0)), text)


# --- the binary ------------------------------------------------------------------------------
class Binary:
    """What `paintbrush` offers: subcommands, their flags, and the scorer's metric series."""

    def __init__(self, path):
        self.path = path
        self._flags = {}
        self._defaults = {}
        self._series = None
        self.series_error = None
        # One scratch folder for the process, so identical dry runs (self-test) hit the cache.
        self._scratch = tempfile.TemporaryDirectory(prefix="k8s-check-")
        self.scratch = self._scratch.name
        self.dry_runs = {}  # (argv, files) -> (rc, output)

    def flags(self, command):
        """The flags `paintbrush COMMAND --help` lists, or None if there is no such command."""
        if command not in self._flags:
            run = subprocess.run([self.path, command, "--help"], capture_output=True, text=True,
                                 timeout=30)
            text = run.stdout + run.stderr
            if run.returncode != 0 or ("usage: paintbrush %s" % command) not in text:
                self._flags[command] = None
            else:
                section = text.split("\nflags:\n", 1)[-1]
                self._flags[command] = set(re.findall(r"^\s+--([a-z0-9][a-z0-9-]*)", section,
                                                      re.MULTILINE))
                # A numbered family, `--stageN ... (N = 1..4)`: --stage1 .. --stage4.
                for prefix, top in re.findall(r"^\s+--([a-z0-9-]+)N .*\(N = 1\.\.(\d+)\)$", section,
                                              re.MULTILINE):
                    self._flags[command].update("%s%d" % (prefix, n) for n in range(1, int(top) + 1))
                for name, value in re.findall(r"^\s+--([a-z0-9-]+) .*\(default: ([^)]*)\)$",
                                              section, re.MULTILINE):
                    self._defaults[(command, name)] = value
        return self._flags[command]

    def default(self, command, flag):
        """The default `--help` states for a flag, or None."""
        self.flags(command)
        return self._defaults.get((command, flag))

    def scorer_series(self):
        """Names of the series a mock scorer serves on /metrics (it is started and stopped);
        empty, with `series_error` set, when that fails."""
        if self._series is None:
            try:
                self._series = self._scrape_scorer()
            except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
                self._series, self.series_error = set(), str(exc)
        return self._series

    def _scrape_scorer(self):
        proc = subprocess.Popen(
            [self.path, "scorer", "--stage", "1", "--backend", "mock", "--resolution", "8",
             "--host", "127.0.0.1", "--port", "0", "--metrics-port", "0"],
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        try:
            port, deadline = None, time.time() + 20
            while port is None and time.time() < deadline:
                ready, _, _ = select.select([proc.stdout], [], [], 0.5)
                if ready:
                    line = proc.stdout.readline()
                    if not line:
                        break
                    match = re.search(r"metrics [^ ]*:(\d+)", line)
                    port = match and int(match.group(1))
            if port is None:
                raise RuntimeError("`paintbrush scorer` printed no metrics address within 20 s")
            with urllib.request.urlopen("http://127.0.0.1:%d/metrics" % port, timeout=10) as r:
                body = r.read().decode()
        finally:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        return {re.split(r"[{ ]", line, 1)[0] for line in body.splitlines()
                if line and not line.startswith("#")}


# --- rendering and schemas -------------------------------------------------------------------
def load_validator(shared):
    path = os.path.join(shared, "k8s-schemas", "validate.py")
    spec = importlib.util.spec_from_file_location("k8s_validate", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class Schemas:
    """Strict schema validation through the shared validate.py (fail on unknown kinds)."""

    def __init__(self, module):
        self.module = module
        self.store = module.SchemaStore(module.DEFAULT_SCHEMA_DIR)
        self.opts = argparse.Namespace(fail_on_skip=True, all_errors=False)

    def check(self, tree, docs, problems):
        for i, doc in enumerate(docs):
            lines = []
            status = self.module.validate_doc(self.store, doc, "%s[%d]" % (tree, i), self.opts,
                                              lines)
            if status != "OK":
                problems.add(tree, "schema: " + " ".join(lines))


_COMPOSED_DIRS = {}


def tree_dir(k8s_dir, tree):
    """The kustomization directory of a tree; composed trees get a temporary one (kustomize
    takes only relative paths, so it points back into k8s_dir relatively)."""
    if tree not in COMPOSED:
        return os.path.join(k8s_dir, tree)
    key = (os.path.realpath(k8s_dir), tree)
    if key not in _COMPOSED_DIRS:
        directory = tempfile.mkdtemp(prefix="k8s-composed-")
        atexit.register(shutil.rmtree, directory, True)
        overlay, components = COMPOSED[tree]
        relative = lambda path: os.path.relpath(os.path.join(key[0], path), directory)
        with open(os.path.join(directory, "kustomization.yaml"), "w", encoding="utf-8") as fh:
            yaml.safe_dump({"apiVersion": "kustomize.config.k8s.io/v1beta1",
                            "kind": "Kustomization", "resources": [relative(overlay)],
                            "components": [relative(c) for c in components]}, fh)
        _COMPOSED_DIRS[key] = directory
    return _COMPOSED_DIRS[key]


class Renderer:
    """`kubectl kustomize` plus schema validation, cached by the content of the files a
    kustomization reads (the self-test re-renders only what a mutation touched)."""

    def __init__(self, schemas, yaml_loader):
        self.schemas, self.loader = schemas, yaml_loader
        self._cache = {}

    @staticmethod
    def _inputs(directory, seen):
        """Every file of the kustomization in `directory` and of the directories it uses."""
        directory = os.path.realpath(directory)
        if directory in seen:
            return
        seen.add(directory)
        for folder, _, names in os.walk(directory):
            for name in sorted(names):
                yield os.path.join(folder, name)
        try:
            with open(os.path.join(directory, "kustomization.yaml"), encoding="utf-8") as fh:
                kustomization = yaml.safe_load(fh) or {}
        except (OSError, yaml.YAMLError):
            return
        entries = (kustomization.get("resources") or []) + (kustomization.get("components") or [])
        for entry in entries:
            path = os.path.join(directory, entry)
            if os.path.isdir(path):
                yield from Renderer._inputs(path, seen)

    def render(self, k8s_dir, tree):
        """(objects or None, problems) for one tree."""
        digest = hashlib.sha256()
        for path in Renderer._inputs(tree_dir(k8s_dir, tree), set()):
            digest.update(os.path.relpath(path, k8s_dir).encode() + b"\0")
            with open(path, "rb") as fh:
                digest.update(fh.read() + b"\0")
        key = (tree, digest.hexdigest())
        if key not in self._cache:
            problems = Problems()
            run = subprocess.run(["kubectl", "kustomize", tree_dir(k8s_dir, tree)],
                                 capture_output=True, text=True, timeout=60)
            docs = None
            if run.returncode != 0:
                problems.add(tree, "kubectl kustomize failed: " + run.stderr.strip())
            else:
                docs = [d for d in yaml.load_all(run.stdout, Loader=self.loader) if d is not None]
                self.schemas.check(tree, docs, problems)
            self._cache[key] = (docs, problems.lines)
        return self._cache[key]


# --- the model of one rendered tree ----------------------------------------------------------
class Pod:
    """One pod template and the workload that owns it."""

    def __init__(self, owner, template, namespace):
        self.owner = owner
        self.where = describe(owner)
        self.labels = template.get("metadata", {}).get("labels") or {}
        self.annotations = template.get("metadata", {}).get("annotations") or {}
        self.spec = template.get("spec") or {}
        self.namespace = namespace
        self.containers = self.spec.get("containers") or []

    def ports(self):
        """(container, port) pairs."""
        return [(c, p) for c in self.containers for p in c.get("ports") or []]

    def port_named(self, name):
        for _, port in self.ports():
            if port.get("name") == name:
                return port
        return None


class Tree:
    def __init__(self, name, docs):
        self.name = name
        self.docs = docs
        namespaces = {d.get("metadata", {}).get("namespace") for d in docs}
        namespaces.discard(None)
        # Base is namespace-agnostic: its pods see this placeholder for metadata.namespace.
        self.namespace = namespaces.pop() if len(namespaces) == 1 else "NAMESPACE"
        self.pods = []
        for doc in docs:
            if doc.get("kind") in WORKLOAD_KINDS:
                template = (doc.get("spec") or {}).get("template") or {}
                self.pods.append(Pod(doc, template, self.namespace))

    def of_kind(self, kind):
        return [d for d in self.docs if d.get("kind") == kind]

    def get(self, kind, name):
        for doc in self.of_kind(kind):
            if doc.get("metadata", {}).get("name") == name:
                return doc
        return None

    def pods_matching(self, selector):
        return [p for p in self.pods if selector_matches(selector, p.labels)]


# --- command lines ---------------------------------------------------------------------------
class Invocation:
    """One `paintbrush SUBCOMMAND ...` in a container, with its words unexpanded."""

    def __init__(self, pod, container, words, shell_script=None, program="paintbrush"):
        self.pod, self.container, self.words = pod, container, words
        self.subcommand = words[0] if words else ""
        self.shell_script = shell_script
        self.program = program  # the word that names the binary

    def flags(self):
        """[(name, value or None)] in order; value None for a switch or a flag at the end."""
        out, words, i = [], self.words[1:], 0
        while i < len(words):
            word = words[i]
            if word.startswith("--"):
                if "=" in word:
                    name, value = word[2:].split("=", 1)
                elif i + 1 < len(words) and not words[i + 1].startswith("--"):
                    name, value = word[2:], words[i + 1]
                    i += 1
                else:
                    name, value = word[2:], None
                out.append((name, value))
            i += 1
        return out

    def flag(self, name):
        for flag_name, value in self.flags():
            if flag_name == name:
                return value
        return None


def shell_commands(script):
    """Simple commands (lists of words) of a POSIX sh script, keywords stripped."""
    script = script.replace("\\\n", " ")
    commands = []
    for line in script.splitlines():
        lexer = shlex.shlex(line, posix=True, punctuation_chars=";&|()")
        lexer.whitespace_split = True
        lexer.commenters = "#"
        current = []
        for token in list(lexer) + [";"]:
            if token and set(token) <= set(";&|()"):
                if current:
                    commands.append(current)
                current = []
            else:
                current.append(token)
    keywords = {"if", "then", "else", "elif", "fi", "do", "done", "while", "until", "exec", "!",
                "time", "command"}
    cleaned = []
    for words in commands:
        while words and words[0] in keywords:
            words = words[1:]
        if words:
            cleaned.append(words)
    return cleaned


def runtime_stage(dockerfile):
    """The text of the stage named `runtime` (the CPU image the manifests run), else the last."""
    stages = re.split(r"(?im)^FROM\s", dockerfile)[1:] or [dockerfile]
    named = [st for st in stages if re.match(r"(?i)\S+\s+AS\s+runtime\s*$", st.split("\n", 1)[0])]
    return named[0] if named else stages[-1]


def entrypoint(dockerfile):
    """The runtime stage's ENTRYPOINT as a list (exec form), or []."""
    stage = runtime_stage(dockerfile)
    found = re.findall(r"(?im)^ENTRYPOINT\s+(\[.*\])\s*$", stage)
    return json.loads(found[-1]) if found else []


def argv_invocations(pod, container, argv):
    """The paintbrush invocations of one argv: direct, or in the script of `sh -c`."""
    for i, word in enumerate(argv):
        if os.path.basename(word) == "paintbrush":
            return [Invocation(pod, container, argv[i + 1:], program=word)]
        if os.path.basename(word) in SHELLS and i + 2 < len(argv) and argv[i + 1] == "-c":
            script = argv[i + 2]
            return [Invocation(pod, container, words[1:], shell_script=script, program=words[0])
                    for words in shell_commands(script)
                    if os.path.basename(words[0]) == "paintbrush"]
    return []


def invocations(pod, image_entrypoint):
    """Every paintbrush invocation in the pod's containers."""
    out = []
    for container in pod.containers:
        argv = list(container.get("command") or image_entrypoint)
        argv += list(container.get("args") or [])
        out += argv_invocations(pod, container, argv)
    return out


def probe_invocations(pod, container):
    """(kind, probe, paintbrush invocations) for each exec probe of the container."""
    for kind in PROBE_KINDS:
        probe = container.get(kind) or {}
        if "exec" in probe:
            command = list((probe["exec"] or {}).get("command") or [])
            yield kind, probe, argv_invocations(pod, container, command)


def container_env(tree, pod, container, problems, extra=None):
    """The container's environment as Kubernetes computes it (placeholders where unknown)."""
    env = dict(extra or {})
    for var in container.get("env") or []:
        name = var["name"]
        if "value" in var:
            value = str(var["value"])
            for ref in k8s_vars(value):
                if ref not in env:
                    problems.add("%s %s" % (tree.name, pod.where),
                                 "env %s uses $(%s), which is not defined before it" % (name, ref))
            env[name] = expand_k8s(value, env)
            continue
        source = var.get("valueFrom") or {}
        if "fieldRef" in source:
            path = source["fieldRef"].get("fieldPath", "")
            env[name] = pod.namespace if path == "metadata.namespace" else "<%s>" % path
        elif "configMapKeyRef" in source:
            ref = source["configMapKeyRef"]
            config_map = tree.get("ConfigMap", ref.get("name"))
            data = (config_map or {}).get("data") or {}
            if ref.get("key") in data:
                env[name] = str(data[ref["key"]])
            else:
                if not ref.get("optional"):
                    problems.add("%s %s" % (tree.name, pod.where),
                                 "env %s: ConfigMap %s has no key %s" % (
                                     name, ref.get("name"), ref.get("key")))
                env[name] = "<missing>"
        elif "resourceFieldRef" in source:
            ref = source["resourceFieldRef"]
            kind, resource = ref.get("resource", ".").split(".", 1)
            target = container
            if ref.get("containerName"):
                target = next((c for c in pod.containers if c["name"] == ref["containerName"]), {})
            amount = ((target.get("resources") or {}).get(kind) or {}).get(resource)
            if amount is None:
                problems.add("%s %s" % (tree.name, pod.where),
                             "env %s: container has no %s" % (name, ref.get("resource")))
                env[name] = "<missing>"
            else:
                env[name] = str(math.ceil(quantity(amount) / quantity(ref.get("divisor", "1"))))
        else:
            env[name] = "<%s>" % name
    return env


def shell_expand(word, variables):
    return re.sub(r"\$\{?([A-Za-z_][A-Za-z0-9_]*)\}?",
                  lambda m: variables.get(m.group(1), m.group(0)), word)


def shell_assignments(script, variables):
    """Evaluates the script's top-level NAME=value lines in order."""
    out = dict(variables)
    for line in script.splitlines():
        match = re.match(r"^\s*([A-Za-z_][A-Za-z0-9_]*)=(.*)$", line)
        if match:
            words = shlex.split(match.group(2))
            out[match.group(1)] = shell_expand(words[0] if words else "", out)
    return out


# --- checks ----------------------------------------------------------------------------------
def check_namespaces(tree, problems):
    namespaced = [d for d in tree.docs if d.get("kind") != "Namespace"]
    if tree.name == "base":
        for doc in namespaced:
            if doc.get("metadata", {}).get("namespace"):
                problems.add(tree.name, "%s sets a namespace; base must stay namespace-agnostic"
                             % describe(doc))
        return
    spaces = {d.get("metadata", {}).get("namespace") for d in namespaced}
    if len(spaces) != 1 or None in spaces:
        problems.add(tree.name, "objects are spread over namespaces %s" % sorted(map(str, spaces)))


def check_services(tree, problems):
    for service in tree.of_kind("Service"):
        where = "%s %s" % (tree.name, describe(service))
        selector = (service.get("spec") or {}).get("selector")
        if not selector:
            problems.add(where, "has no selector")
            continue
        owners = {p.where for p in tree.pods_matching(selector)}
        if len(owners) != 1:
            problems.add(where, "selector %s matches the pods of %d workloads %s, not exactly one"
                         % (selector, len(owners), sorted(owners)))
            continue
        pods = tree.pods_matching(selector)
        for port in service["spec"].get("ports") or []:
            target = port.get("targetPort", port.get("port"))
            for pod in pods:
                declared = [p for _, p in pod.ports()
                            if p.get("name") == target or p.get("containerPort") == target]
                if not declared:
                    problems.add(where, "port %s: targetPort %r is not a containerPort of %s"
                                 % (port.get("name"), target, pod.where))


def check_probes(tree, problems):
    for pod in tree.pods:
        for container in pod.containers:
            declared = {p.get("containerPort") for p in container.get("ports") or []}
            names = {p.get("name") for p in container.get("ports") or []}
            for kind in ("startupProbe", "readinessProbe", "livenessProbe"):
                probe = container.get(kind)
                if not probe:
                    continue
                for action in ("grpc", "httpGet", "tcpSocket"):
                    if action in probe:
                        port = probe[action].get("port")
                        if port not in declared and port not in names:
                            problems.add("%s %s" % (tree.name, pod.where),
                                         "container %s %s port %r is not a declared containerPort"
                                         % (container["name"], kind, port))


def check_commands(tree, binary, image_entrypoint, problems, peers):
    """Flags exist; servers listen where the pod says; peer addresses reach the right pods."""
    for pod in tree.pods:
        where = "%s %s" % (tree.name, pod.where)
        calls = invocations(pod, image_entrypoint)
        if not calls:
            problems.add(where, "runs no `paintbrush` command (entrypoint %s)" % image_entrypoint)
        for call in calls:
            env = container_env(tree, pod, call.container, Problems())
            known = binary.flags(call.subcommand)
            used = [name for name, _ in call.flags()]
            if known is None:
                problems.add(where, "`paintbrush %s` is not a subcommand of %s; it would need "
                             "flags: %s" % (call.subcommand, binary.path,
                                            " ".join("--" + f for f in used)))
            else:
                missing = [f for f in used if f not in known]
                if missing:
                    problems.add(where, "`paintbrush %s` has no flag(s) %s (see `paintbrush %s "
                                 "--help`)" % (call.subcommand,
                                               " ".join("--" + f for f in missing),
                                               call.subcommand))
            if call.subcommand in SERVER_COMMANDS:
                check_listen_ports(where, pod, call, env, problems)
            for flag, value in call.flags():
                if flag in PEER_FLAGS and value is not None:
                    if call.shell_script is not None:
                        value = shell_expand(value, shell_assignments(call.shell_script, env))
                    check_peer(where, flag, expand_k8s(value, env), call, peers, image_entrypoint,
                               problems)


def check_listen_ports(where, pod, call, env, problems):
    for flag, port_name in (("port", "grpc"), ("metrics-port", "metrics")):
        value = call.flag(flag)
        declared = pod.port_named(port_name)
        if declared is None:
            problems.add(where, "declares no containerPort named %s" % port_name)
        elif value is None or expand_k8s(value, env) != str(declared.get("containerPort")):
            problems.add(where, "`paintbrush %s --%s %s` but containerPort %s is %s"
                         % (call.subcommand, flag, value, port_name, declared.get("containerPort")))
    scrape_port = pod.annotations.get("prometheus.io/port")
    metrics = pod.port_named("metrics")
    if scrape_port is not None and metrics and scrape_port != str(metrics.get("containerPort")):
        problems.add(where, "annotation prometheus.io/port %s is not the metrics containerPort %s"
                     % (scrape_port, metrics.get("containerPort")))


def check_peer(where, flag, value, call, peers, image_entrypoint, problems):
    """An address list must name headless Services whose pods run the right process, speaking
    the same TLS as the client `call`."""
    pod = call.pod
    wanted_command, wanted_flag = PEER_FLAGS[flag]
    for address in value.split(","):
        target = re.sub(r"^dns:(//[^/]*)?/", "", address)
        host, _, port = target.rpartition(":")
        labels = host.split(".")
        name = labels[0]
        if len(labels) > 1 and labels[1] != pod.namespace:
            problems.add(where, "--%s %s: namespace %s is not the pod's (%s)"
                         % (flag, address, labels[1], pod.namespace))
        service = None
        for tree in peers:
            service = service or tree.get("Service", name)
        if service is None:
            problems.add(where, "--%s %s: no Service %s" % (flag, address, name))
            continue
        spec = service.get("spec") or {}
        if spec.get("clusterIP") != "None" and address.startswith("dns:"):
            problems.add(where, "--%s %s: Service %s is not headless, so client-side balancing "
                         "sees one address" % (flag, address, name))
        ports = [p for p in spec.get("ports") or [] if str(p.get("port")) == port]
        if not ports:
            problems.add(where, "--%s %s: Service %s has no port %s" % (flag, address, name, port))
        tree = next(t for t in peers if t.get("Service", name) is service)
        for peer in tree.pods_matching(spec.get("selector")):
            servers = [c for c in invocations(peer, image_entrypoint)
                       if c.subcommand == wanted_command and
                       (wanted_flag is None or c.flag(wanted_flag[0]) == wanted_flag[1])]
            if not servers:
                wanted = wanted_command + (" --%s=%s" % wanted_flag if wanted_flag else "")
                problems.add(where, "--%s %s: Service %s selects %s, which does not run "
                             "`paintbrush %s`" % (flag, address, name, peer.where, wanted))
            for server in servers:
                check_tls_link(where, "--%s %s" % (flag, address), call, server, peer, problems)


def has_flag(call, name):
    return any(flag == name for flag, _ in call.flags())


def check_tls_link(where, link, client, server, peer, problems):
    """Both ends of a link agree on TLS: a CA to verify a TLS server, a certificate for a
    server that requires one, no TLS towards a plaintext one."""
    serves_tls, wants_cert = has_flag(server, "tls-cert"), has_flag(server, "tls-client-ca")
    if serves_tls and not has_flag(client, "tls-ca"):
        problems.add(where, "%s: %s serves TLS (--tls-cert) but this client has no --tls-ca"
                     % (link, peer.where))
    if not serves_tls and has_flag(client, "tls-ca"):
        problems.add(where, "%s: this client speaks TLS (--tls-ca) but %s serves plaintext"
                     % (link, peer.where))
    if wants_cert and not has_flag(client, "tls-client-cert"):
        problems.add(where, "%s: %s requires client certificates (--tls-client-ca) but this "
                     "client has no --tls-client-cert" % (link, peer.where))


def check_secret_files(where, call, problems, label=""):
    """The certificate, key and token files `call` names lie in its container's Secret mounts."""
    secrets = {v["name"] for v in call.pod.spec.get("volumes") or [] if "secret" in v}
    mounts = [m for m in call.container.get("volumeMounts") or [] if m.get("name") in secrets]
    for flag, value in call.flags():
        if flag not in SECRET_FILE_FLAGS or value is None:
            continue
        if not any(value.startswith(m["mountPath"].rstrip("/") + "/") for m in mounts):
            problems.add(where, "%s--%s %s: not in a mounted Secret volume" % (label, flag, value))


def check_tls_files(tree, image_entrypoint, problems):
    """Certificates, keys and tokens come from mounted Secrets; TLS servers have no kubelet
    gRPC probes, which speak plaintext, and report readiness through `paintbrush health`."""
    for pod in tree.pods:
        where = "%s %s" % (tree.name, pod.where)
        for call in invocations(pod, image_entrypoint):
            check_secret_files(where, call, problems)
            if call.subcommand in SERVER_COMMANDS and has_flag(call, "tls-cert"):
                name = call.container["name"]
                for kind in PROBE_KINDS:
                    if "grpc" in (call.container.get(kind) or {}):
                        problems.add(where, "container %s serves TLS, but its %s is a gRPC probe, "
                                     "which speaks plaintext" % (name, kind))
                if not any(c.subcommand == "health" and kind == "readinessProbe"
                           for kind, _, calls in probe_invocations(pod, call.container)
                           for c in calls):
                    problems.add(where, "container %s serves TLS, but its readinessProbe does not "
                                 "run `paintbrush health` (a TCP check passes while the server "
                                 "still loads)" % name)


def check_exec_probes(tree, binary, image_entrypoint, problems):
    """Exec probes run `paintbrush health` against their own container's server."""
    program = next((w for w in image_entrypoint if os.path.basename(w) == "paintbrush"), None)
    for pod in tree.pods:
        where = "%s %s" % (tree.name, pod.where)
        servers = {id(c.container): c for c in invocations(pod, image_entrypoint)
                   if c.subcommand in SERVER_COMMANDS}
        for container in pod.containers:
            # The kubelet expands $(VAR) in exec probes only from env entries with a literal value.
            literal = {v["name"] for v in container.get("env") or [] if "value" in v}
            for kind, probe, calls in probe_invocations(pod, container):
                label = "container %s %s: " % (container["name"], kind)
                for word in probe["exec"].get("command") or []:
                    for ref in k8s_vars(word):
                        if ref not in literal:
                            problems.add(where, "%s$(%s) stays unexpanded: the kubelet expands "
                                         "only env entries with a literal value in exec probes "
                                         "(use a shell's ${%s})" % (label, ref, ref))
                if not calls:
                    problems.add(where, "%sruns no `paintbrush` command" % label)
                for call in calls:
                    check_health_probe(where, label, tree, call, probe, servers.get(id(container)),
                                       binary, program, problems)


def check_health_probe(where, label, tree, call, probe, server, binary, program, problems):
    """One `paintbrush health` probe against `server`, the container's own process."""
    pod, container = call.pod, call.container
    if program and call.program != program and call.program != "paintbrush":
        problems.add(where, "%sruns %s, but the image's binary is %s" % (label, call.program,
                                                                        program))
    if call.subcommand != "health":
        problems.add(where, "%sruns `paintbrush %s`; probes run `paintbrush health`"
                     % (label, call.subcommand))
        return
    known = binary.flags("health")
    if known is None:
        problems.add(where, "%s`paintbrush health` is not a subcommand of %s" % (label,
                                                                                 binary.path))
        return
    missing = [name for name, _ in call.flags() if name not in known]
    if missing:
        problems.add(where, "%s`paintbrush health` has no flag(s) %s (see `paintbrush health "
                     "--help`)" % (label, " ".join("--" + f for f in missing)))
    env = container_env(tree, pod, container, Problems())
    variables = dict(env)
    if call.shell_script is not None:
        variables = shell_assignments(call.shell_script, env)
        for ref in re.findall(r"\$\{?([A-Za-z_][A-Za-z0-9_]*)", call.shell_script):
            if ref not in variables and ref not in {"HOME", "PATH", "HOSTNAME"}:
                problems.add(where, "%sshell script uses ${%s}, which nothing defines"
                             % (label, ref))

    def value(flag):
        raw = call.flag(flag)
        return None if raw is None else shell_expand(expand_k8s(raw, env), variables)

    address = value("address")
    if address is None:
        problems.add(where, "%s`paintbrush health` has no --address" % label)
    else:
        host, _, port = address.rpartition(":")
        if host not in LOOPBACK_HOSTS:
            problems.add(where, "%s--address %s is not this pod's loopback (%s)"
                         % (label, address, ", ".join(sorted(LOOPBACK_HOSTS))))
        ports = {str(p.get("containerPort")) for p in container.get("ports") or []}
        if port not in ports:
            problems.add(where, "%s--address %s: port %s is not a containerPort of container %s"
                         % (label, address, port, container["name"]))
        elif server is not None and expand_k8s(server.flag("port") or "", env) != port:
            problems.add(where, "%s--address %s, but `paintbrush %s` listens on --port %s"
                         % (label, address, server.subcommand, server.flag("port")))
    if server is None:
        problems.add(where, "%scontainer %s runs no paintbrush server to ask"
                     % (label, container["name"]))
    else:
        service = value("service") or ""
        if service not in ("", HEALTH_SERVICES[server.subcommand]):
            problems.add(where, "%s--service %s: `paintbrush %s` reports health for \"\" and %s"
                         % (label, service, server.subcommand, HEALTH_SERVICES[server.subcommand]))
        check_tls_link(where, label.rstrip(": "), call, server, pod, problems)
    check_secret_files(where, call, problems, label)
    if has_flag(call, "tls-ca"):
        name = value("tls-server-name")
        if name is None:
            problems.add(where, "%scalls %s over TLS without --tls-server-name, so the server's "
                         "certificate must carry that address" % (label, address or "its server"))
        else:
            labels = name.split(".")
            service = tree.get("Service", labels[0])
            if service is None or not selector_matches(
                    (service.get("spec") or {}).get("selector"), pod.labels):
                problems.add(where, "%s--tls-server-name %s: no Service %s selects this pod, so "
                             "its certificate need not carry the name" % (label, name, labels[0]))
            if len(labels) > 1 and labels[1] != pod.namespace:
                problems.add(where, "%s--tls-server-name %s: namespace %s is not the pod's (%s)"
                             % (label, name, labels[1], pod.namespace))
    timeout_ms = value("timeout-ms") or binary.default("health", "timeout-ms") or "0"
    try:
        if float(timeout_ms) >= 1000 * probe.get("timeoutSeconds", 1):
            problems.add(where, "%stimeoutSeconds %s is not above --timeout-ms %s: the kubelet "
                         "would kill the probe before it says why it failed"
                         % (label, probe.get("timeoutSeconds", 1), timeout_ms))
    except ValueError:
        problems.add(where, "%s--timeout-ms %s is not a number" % (label, timeout_ms))


def check_variables(tree, image_entrypoint, problems):
    """$(VAR) in command/args and ${VAR} in shell scripts must be defined."""
    for pod in tree.pods:
        where = "%s %s" % (tree.name, pod.where)
        indexed = (pod.owner.get("spec") or {}).get("completionMode") == "Indexed"
        for container in pod.containers:
            env = container_env(tree, pod, container, problems)
            words = list(container.get("command") or []) + list(container.get("args") or [])
            for word in words:
                for ref in k8s_vars(word):
                    if ref not in env:
                        problems.add(where, "container %s uses $(%s), which is not in its env"
                                     % (container["name"], ref))
        scripts = {c.shell_script: c for c in invocations(pod, image_entrypoint) if c.shell_script}
        for call in scripts.values():
            defined = set(container_env(tree, pod, call.container, Problems()))
            defined |= set(re.findall(r"(?m)^\s*([A-Za-z_][A-Za-z0-9_]*)=", call.shell_script))
            defined |= {"HOME", "PATH", "HOSTNAME"}
            if indexed:
                defined.add("JOB_COMPLETION_INDEX")
            for ref in re.findall(r"\$\{?([A-Za-z_][A-Za-z0-9_]*)", call.shell_script):
                if ref not in defined:
                    problems.add(where, "shell script uses ${%s}, which nothing defines" % ref)


def check_references(tree, problems):
    """Volumes, claims, ConfigMaps and ServiceAccounts that pods name exist in the tree."""
    for pod in tree.pods:
        where = "%s %s" % (tree.name, pod.where)
        volumes = {v["name"]: v for v in pod.spec.get("volumes") or []}
        for container in pod.containers:
            for mount in container.get("volumeMounts") or []:
                if mount["name"] not in volumes:
                    problems.add(where, "mounts volume %s, which the pod does not declare"
                                 % mount["name"])
        for volume in volumes.values():
            claim = (volume.get("persistentVolumeClaim") or {}).get("claimName")
            if claim and tree.get("PersistentVolumeClaim", claim) is None:
                problems.add(where, "volume %s: no PersistentVolumeClaim %s"
                             % (volume["name"], claim))
            config_map = (volume.get("configMap") or {}).get("name")
            if config_map and tree.get("ConfigMap", config_map) is None:
                problems.add(where, "volume %s: no ConfigMap %s" % (volume["name"], config_map))
        account = pod.spec.get("serviceAccountName")
        if account and tree.get("ServiceAccount", account) is None:
            problems.add(where, "no ServiceAccount %s" % account)


def check_security(tree, uid, problems):
    """Restricted Pod Security Standard, the image's uid, requests and limits."""
    for pod in tree.pods:
        where = "%s %s" % (tree.name, pod.where)
        pod_sc = pod.spec.get("securityContext") or {}
        account = tree.get("ServiceAccount", pod.spec.get("serviceAccountName", "default")) or {}
        automount = pod.spec.get("automountServiceAccountToken",
                                 account.get("automountServiceAccountToken"))
        if automount is not False:
            problems.add(where, "mounts a service account token (automountServiceAccountToken)")
        for container in pod.containers:
            sc = container.get("securityContext") or {}
            name = container["name"]

            def setting(key):
                return sc.get(key, pod_sc.get(key))

            if setting("runAsNonRoot") is not True:
                problems.add(where, "container %s: runAsNonRoot is not true" % name)
            if uid is not None and setting("runAsUser") not in (None, uid):
                problems.add(where, "container %s: runAsUser %s, the image's user is %s"
                             % (name, setting("runAsUser"), uid))
            if (setting("seccompProfile") or {}).get("type") not in ("RuntimeDefault", "Localhost"):
                problems.add(where, "container %s: no RuntimeDefault seccompProfile" % name)
            if sc.get("allowPrivilegeEscalation") is not False:
                problems.add(where, "container %s: allowPrivilegeEscalation is not false" % name)
            if "ALL" not in ((sc.get("capabilities") or {}).get("drop") or []):
                problems.add(where, "container %s: capabilities do not drop ALL" % name)
            if sc.get("readOnlyRootFilesystem") is not True:
                problems.add(where, "container %s: root filesystem is writable" % name)
            resources = container.get("resources") or {}
            for kind in ("requests", "limits"):
                for resource in ("cpu", "memory"):
                    if resource not in (resources.get(kind) or {}):
                        problems.add(where, "container %s: no %s.%s" % (name, kind, resource))
            for resource, request in (resources.get("requests") or {}).items():
                limit = (resources.get("limits") or {}).get(resource)
                if limit is not None and quantity(request) > quantity(limit):
                    problems.add(where, "container %s: %s request %s above its limit %s"
                                 % (name, resource, request, limit))


def check_memory_budget(tree, image_entrypoint, problems):
    """A renderer's --memory-budget-mb must fit under its memory limit."""
    for pod in tree.pods:
        for call in invocations(pod, image_entrypoint):
            budget = call.flag("memory-budget-mb")
            if call.subcommand != "renderer" or budget is None:
                continue
            env = container_env(tree, pod, call.container, Problems())
            limit = ((call.container.get("resources") or {}).get("limits") or {}).get("memory")
            try:
                budget_bytes = float(expand_k8s(budget, env)) * 2**20
            except ValueError:
                problems.add("%s %s" % (tree.name, pod.where),
                             "--memory-budget-mb %s is not a number" % budget)
                continue
            if limit is None or budget_bytes >= quantity(limit):
                problems.add("%s %s" % (tree.name, pod.where),
                             "--memory-budget-mb %s MiB does not fit under the memory limit %s"
                             % (expand_k8s(budget, env), limit))


def check_timing(tree, binary, image_entrypoint, problems):
    """Servers drain within the pod's grace period; the coordinator's startup probe outlasts
    its wait for the two scorer pools."""
    for pod in tree.pods:
        where = "%s %s" % (tree.name, pod.where)
        for call in invocations(pod, image_entrypoint):
            if call.subcommand not in SERVER_COMMANDS or binary.flags(call.subcommand) is None:
                continue
            env = container_env(tree, pod, call.container, Problems())

            def seconds(flag, scale=1.0):
                value = call.flag(flag) or binary.default(call.subcommand, flag) or "0"
                try:
                    return float(expand_k8s(value, env)) * scale
                except ValueError:
                    problems.add(where, "--%s %s is not a number" % (flag, value))
                    return 0.0

            drain = seconds("grace-seconds") + seconds("drain-notice-ms", 1e-3)
            period = pod.spec.get("terminationGracePeriodSeconds", 30)
            if drain >= period:
                problems.add(where, "`paintbrush %s` drains for %g s, but terminationGracePeriod"
                             "Seconds is %s" % (call.subcommand, drain, period))
            if call.subcommand == "coordinator":
                probe = call.container.get("startupProbe") or {}
                window = probe.get("initialDelaySeconds", 0) + probe.get(
                    "periodSeconds", 10) * probe.get("failureThreshold", 3)
                wait = 2 * seconds("connect-timeout-seconds")
                if window < wait:
                    problems.add(where, "startup probe gives up after %s s, but the coordinator "
                                 "may wait %g s for its scorer pools" % (window, wait))


def check_autoscalers(tree, adapter_rules, binary, problems):
    for hpa in tree.of_kind("HorizontalPodAutoscaler"):
        where = "%s %s" % (tree.name, describe(hpa))
        ref = hpa["spec"]["scaleTargetRef"]
        target = tree.get(ref.get("kind"), ref.get("name"))
        if target is None or ref.get("kind") != "Deployment":
            problems.add(where, "scaleTargetRef %s/%s is not a Deployment here"
                         % (ref.get("kind"), ref.get("name")))
            continue
        if "replicas" in target.get("spec", {}):
            problems.add(where, "Deployment %s sets replicas, which every apply would force back "
                         "over the autoscaler" % ref["name"])
        for metric in hpa["spec"].get("metrics") or []:
            if metric.get("type") != "Pods":
                continue
            name = metric["pods"]["metric"]["name"]
            rules = [r for r in adapter_rules if (r.get("name") or {}).get("as") == name]
            if not rules:
                problems.add(where, "Pods metric %s is produced by no prometheus-adapter rule in "
                             "k8s/monitoring" % name)
                continue
            series = re.match(r"\s*([A-Za-z_:][A-Za-z0-9_:]*)", rules[0].get("seriesQuery", ""))
            exported = binary.scorer_series()
            if binary.series_error:
                problems.add(where, "cannot read a scorer's /metrics: %s" % binary.series_error)
                continue
            if not series or series.group(1) not in exported:
                problems.add(where, "metric %s comes from series %s, which `paintbrush scorer` "
                             "does not export (it has: %s)" % (
                                 name, series and series.group(1),
                                 ", ".join(sorted(s for s in exported if "paintbrush" in s))))


def adapter_rules_of(tree):
    rules = []
    for config_map in tree.of_kind("ConfigMap"):
        text = (config_map.get("data") or {}).get("config.yaml")
        if text:
            rules += (yaml.safe_load(text) or {}).get("rules") or []
    return rules


def check_disruption_budgets(tree, problems):
    for pdb in tree.of_kind("PodDisruptionBudget"):
        owners = {p.where for p in tree.pods_matching(pdb["spec"].get("selector"))}
        if len(owners) != 1:
            problems.add("%s %s" % (tree.name, describe(pdb)),
                         "selector matches the pods of %d workloads %s, not exactly one"
                         % (len(owners), sorted(owners)))


def check_network_policies(tree, all_pods, problems):
    for policy in tree.of_kind("NetworkPolicy"):
        where = "%s %s" % (tree.name, describe(policy))
        selected = tree.pods_matching(policy["spec"].get("podSelector") or {})
        if not selected:
            problems.add(where, "podSelector selects no pod")
        for rule in policy["spec"].get("ingress") or []:
            for port in rule.get("ports") or []:
                if isinstance(port.get("port"), str) and not any(
                        p.port_named(port["port"]) for p in selected):
                    problems.add(where, "port %s is not a containerPort name of any selected pod"
                                 % port["port"])
            for peer in rule.get("from") or []:
                if "podSelector" in peer and "namespaceSelector" not in peer and not any(
                        selector_matches(peer["podSelector"], p.labels) for p in all_pods):
                    problems.add(where, "from podSelector %s matches no Paintbrush pod"
                                 % peer["podSelector"])


def allowed(policies, pod, port, source):
    """Whether the policies let `source` ({namespace, labels}) reach pod:port."""
    applying = [p for p in policies
                if selector_matches(p["spec"].get("podSelector") or {}, pod.labels)
                and "Ingress" in (p["spec"].get("policyTypes") or ["Ingress"])]
    if not applying:
        return True
    for policy in applying:
        for rule in policy["spec"].get("ingress") or []:
            ports = rule.get("ports")
            names = (None, port.get("name"), port.get("containerPort"))
            if ports and not any(p.get("port") in names
                                 and p.get("protocol", "TCP") == port.get("protocol", "TCP")
                                 for p in ports):
                continue
            peers = rule.get("from")
            if not peers:
                return True
            for peer in peers:
                ns_selector, pod_selector = peer.get("namespaceSelector"), peer.get("podSelector")
                if ns_selector is None and pod_selector is None:
                    continue  # ipBlock: not a pod source
                ns_labels = {"kubernetes.io/metadata.name": source["namespace"]}
                ns_ok = (selector_matches(ns_selector, ns_labels) if ns_selector is not None
                         else source["namespace"] == pod.namespace)
                pod_ok = pod_selector is None or selector_matches(pod_selector, source["labels"])
                if ns_ok and pod_ok:
                    return True
    return False


def check_reachability(tree, all_pods, problems):
    """The intended paths, no more: who may reach which port of which component."""
    policies = tree.of_kind("NetworkPolicy")
    if not policies:
        return

    def component(name):
        pods = [p for p in all_pods if p.labels.get("app.kubernetes.io/component") == name]
        return {"namespace": tree.namespace, "labels": pods[0].labels if pods else {}}

    sources = {
        "coordinator": component("coordinator"),
        "batch-edit": component("batch-edit"),
        "renderer": component("renderer"),
        "scorer": component("scorer"),
        "another pod here": {"namespace": tree.namespace, "labels": {"app": "other"}},
        "prometheus": PROMETHEUS,
        "another namespace": {"namespace": "elsewhere", "labels": {"app": "client"}},
    }
    expected = {
        ("renderer", "grpc"): {"coordinator"},
        ("scorer", "grpc"): {"coordinator", "batch-edit"},
        ("coordinator", "grpc"): set(sources),
    }
    for pod in tree.pods:
        kind = pod.labels.get("app.kubernetes.io/component")
        for _, port in pod.ports():
            want = ({"prometheus"} if port.get("name") == "metrics"
                    else expected.get((kind, port.get("name")), set()))
            got = {s for s, src in sources.items() if allowed(policies, pod, port, src)}
            if got != want:
                problems.add("%s %s" % (tree.name, pod.where),
                             "port %s is reachable from %s; intended: %s" % (
                                 port.get("name"), sorted(got) or "nobody",
                                 sorted(want) or "nobody"))


def check_edit_dry_runs(tree, binary, image_entrypoint, problems):
    """Each `paintbrush edit` command line (per Job index) passes --print-config, with the
    files its ConfigMap volumes would hold; a --resume line fails only for want of a checkpoint."""
    if binary.flags("edit") is None:
        return
    for pod in tree.pods:
        where = "%s %s" % (tree.name, pod.where)
        spec = pod.owner.get("spec") or {}
        indices = ([str(i) for i in range(spec.get("completions", 1))]
                   if spec.get("completionMode") == "Indexed" else [None])
        for call in invocations(pod, image_entrypoint):
            if call.subcommand != "edit":
                continue
            mounts = config_map_mounts(tree, pod, call.container)
            volumes = [m["mountPath"].rstrip("/") for m in call.container.get("volumeMounts") or []
                       if m["mountPath"].rstrip("/") not in mounts]
            for index in indices:
                extra = {"JOB_COMPLETION_INDEX": index} if index is not None else {}
                env = container_env(tree, pod, call.container, Problems(), extra)
                if call.shell_script is not None:
                    env = shell_assignments(call.shell_script, env)
                    words = [shell_expand(w, env) for w in call.words]
                else:
                    words = [expand_k8s(w, env) for w in call.words]
                label = "index %s: " % index if index is not None else ""
                dry_run(where, label, words, mounts, volumes, binary, problems)


def config_map_mounts(tree, pod, container):
    """mountPath -> {file name: content} for the container's ConfigMap volumes."""
    volumes = {v["name"]: v for v in pod.spec.get("volumes") or []}
    out = {}
    for mount in container.get("volumeMounts") or []:
        source = (volumes.get(mount["name"]) or {}).get("configMap")
        if source:
            data = (tree.get("ConfigMap", source.get("name")) or {}).get("data") or {}
            items = source.get("items")
            out[mount["mountPath"].rstrip("/")] = (
                {i["path"]: data.get(i["key"], "") for i in items} if items else dict(data))
    return out


def dry_run(where, label, words, mounts, volumes, binary, problems):
    """Runs one edit command line locally: ConfigMap files (`mounts`) are written to scratch,
    paths on other volumes point into empty scratch folders, --out is dropped."""
    scratch = binary.scratch
    argv, files, resume, skip = [binary.path], {}, False, False
    for word in words:
        if skip:
            skip = False
            continue
        if word == "--out":
            skip = True
            continue
        if word.startswith("--out="):
            continue
        resume = resume or word == "--resume" or word.startswith("--resume=")
        original = word
        for mount, content in mounts.items():
            prefix = mount + "/"
            if prefix in word:
                name = word.split(prefix, 1)[1]
                if name not in content:
                    problems.add(where, "%s%s is not in the mounted ConfigMap (it has: %s)"
                                 % (label, mount + "/" + name, ", ".join(sorted(content))))
                    return
                local = os.path.join(scratch, "cm" + mount.replace("/", "_"), name)
                files[local] = content[name]
                word = word.replace(prefix + name, local)
        for mount in volumes:
            if word == original and (word == mount or word.startswith(mount + "/")):
                word = os.path.join(scratch, "volume" + mount.replace("/", "_")) + word[len(mount):]
        argv.append(word)
    # A --resume line meets an empty volume, so only the missing checkpoint may fail it.
    if not resume:
        argv.append("--print-config")
    key = (tuple(argv), tuple(sorted(files.items())))
    if key not in binary.dry_runs:
        for path, content in files.items():
            os.makedirs(os.path.dirname(path), exist_ok=True)
            with open(path, "w", encoding="utf-8") as fh:
                fh.write(content)
        try:
            run = subprocess.run(argv, capture_output=True, text=True, timeout=60)
            binary.dry_runs[key] = (run.returncode, (run.stderr or run.stdout).strip())
        except subprocess.TimeoutExpired:
            binary.dry_runs[key] = (-1, "no answer within 60 s")
    rc, output = binary.dry_runs[key]
    if (resume and rc == 2) or (not resume and rc != 0):
        problems.add(where, "%s`paintbrush %s` is refused (exit %d): %s"
                     % (label, " ".join(words), rc, output.splitlines()[-1] if output else ""))


def check_dockerfile(dockerfile, binary_path, problems):
    """The runtime stage installs the package of every library the binary and shim need."""
    stage = runtime_stage(dockerfile)
    if not entrypoint(dockerfile) or os.path.basename(entrypoint(dockerfile)[-1]) != "paintbrush":
        problems.add("Dockerfile", "the runtime ENTRYPOINT does not end in paintbrush")
    if "libpb_sentencepiece_shim.so" not in stage:
        problems.add("Dockerfile", "the runtime stage does not ship libpb_sentencepiece_shim.so")
    joined = stage.replace("\\\n", " ")
    packages = set()
    for match in re.finditer(r"apt-get install ([^&\n]*)", joined):
        packages |= {w for w in match.group(1).split() if not w.startswith("-")}
    needed = needed_packages(binary_path)
    if needed is None:
        print("note: readelf or the dpkg database missing, runtime libraries not checked")
        return
    for (elf, lib), names in sorted(needed.items()):
        if names and not names & (packages | BASE_IMAGE_PACKAGES):
            problems.add("Dockerfile", "%s needs %s (Debian %s), which the runtime stage does not "
                         "install" % (elf, lib, "/".join(sorted(names))))


_NEEDED = {}


def needed_packages(binary_path):
    """{(elf, library): Debian packages holding it} for the binary and its shim (cached)."""
    if binary_path in _NEEDED:
        return _NEEDED[binary_path]
    lists = glob.glob("/var/lib/dpkg/info/*.list")
    if not shutil.which("readelf") or not lists:
        return None
    shim = os.path.join(os.path.dirname(binary_path), "libpb_sentencepiece_shim.so")
    libs = {}
    for elf in [binary_path] + ([shim] if os.path.exists(shim) else []):
        dynamic = subprocess.run(["readelf", "-d", elf], capture_output=True, text=True).stdout
        for lib in re.findall(r"\(NEEDED\).*\[(.+)\]", dynamic):
            libs[(os.path.basename(elf), lib)] = set()
    # dpkg's file lists directly: `dpkg -S` with patterns takes seconds.
    wanted = {lib for _, lib in libs}
    for path in lists:
        package = os.path.basename(path)[: -len(".list")].split(":")[0]
        with open(path, encoding="utf-8", errors="replace") as fh:
            for line in fh:
                name = line.rstrip("\n").rsplit("/", 1)[-1]
                if name in wanted:
                    for (_, lib), names in libs.items():
                        if lib == name:
                            names.add(package)
    _NEEDED[binary_path] = libs
    return libs


# --- driver ----------------------------------------------------------------------------------
def check_all(k8s_dir, dockerfile_path, binary, renderer, names=TREES):
    """Runs every check on the trees `names`; returns (problems, trees)."""
    problems = Problems()
    with open(dockerfile_path, encoding="utf-8") as fh:
        dockerfile = fh.read()
    image_entrypoint = entrypoint(dockerfile)
    user = re.findall(r"(?im)^USER\s+(\d+)", runtime_stage(dockerfile))
    uid = int(user[-1]) if user else None
    if uid is None:
        problems.add("Dockerfile", "the runtime stage sets no numeric USER")
    check_dockerfile(dockerfile, binary.path, problems)

    trees = {}
    # kubectl and paintbrush run in processes of their own: start them side by side (the
    # binary's answers are cached for the later checks).
    with concurrent.futures.ThreadPoolExecutor(len(names) + 2) as pool:
        warm = [pool.submit(binary.scorer_series),
                pool.submit(lambda: [binary.flags(c) for c in
                                     sorted(SERVER_COMMANDS) + ["edit", "health"]])]
        rendered = list(pool.map(lambda name: renderer.render(k8s_dir, name), names))
        for future in warm:
            future.result()
    for name, (docs, lines) in zip(names, rendered):
        problems.lines += lines
        if docs is not None:
            trees[name] = Tree(name, docs)
    all_pods = [p for t in trees.values() for p in t.pods]
    adapter_rules = [r for t in trees.values() for r in adapter_rules_of(t)]
    if "batch" in trees and BATCH_COMPANION in trees:
        if trees["batch"].namespace != trees[BATCH_COMPANION].namespace:
            problems.add("batch", "namespace %s differs from %s's %s, so its scorer names do not "
                         "resolve" % (trees["batch"].namespace, BATCH_COMPANION,
                                      trees[BATCH_COMPANION].namespace))
    for tree in trees.values():
        peers = [tree] + ([trees[BATCH_COMPANION]] if tree.name == "batch" and
                          BATCH_COMPANION in trees else [])
        check_namespaces(tree, problems)
        check_services(tree, problems)
        check_probes(tree, problems)
        check_commands(tree, binary, image_entrypoint, problems, peers)
        check_tls_files(tree, image_entrypoint, problems)
        check_exec_probes(tree, binary, image_entrypoint, problems)
        check_variables(tree, image_entrypoint, problems)
        check_references(tree, problems)
        check_security(tree, uid, problems)
        check_memory_budget(tree, image_entrypoint, problems)
        check_timing(tree, binary, image_entrypoint, problems)
        check_autoscalers(tree, adapter_rules, binary, problems)
        check_disruption_budgets(tree, problems)
        check_network_policies(tree, all_pods, problems)
        check_reachability(tree, all_pods, problems)
        check_edit_dry_runs(tree, binary, image_entrypoint, problems)
    return problems.lines, trees


# Each mutation: (what it breaks, file under the copy, text to find, replacement, a phrase the
# new problem must contain).
MUTATIONS = [
    ("unknown field", "k8s/base/renderer.yaml", "  revisionHistoryLimit: 3\n",
     "  revisionHistoryLimit: 3\n  replica: 2\n", "schema"),
    ("Service targetPort", "k8s/base/renderer.yaml", "      targetPort: grpc\n",
     "      targetPort: grcp\n", "targetPort 'grcp'"),
    ("Service selector", "k8s/base/scorer-stage2.yaml", '    paintbrush.io/stage: "2"\n  ports:',
     '    paintbrush.io/stage: "3"\n  ports:', "matches the pods of 0 workloads"),
    ("probe port", "k8s/base/coordinator.yaml", "          readinessProbe:\n            grpc:\n"
     "              port: 50050", "          readinessProbe:\n            grpc:\n"
     "              port: 50052", "readinessProbe port 50052"),
    ("unknown flag", "k8s/base/scorer-stage1.yaml", "            - --max-queue=",
     "            - --max-queues=", "no flag(s) --max-queues"),
    ("listen port", "k8s/base/scorer-stage1.yaml", "            - --metrics-port=9102",
     "            - --metrics-port=9103", "--metrics-port 9103"),
    ("peer stage", "k8s/base/coordinator.yaml", "--stage2=dns:///paintbrush-stage2.",
     "--stage2=dns:///paintbrush-stage1.", "does not run `paintbrush scorer --stage=2`"),
    ("HPA target", "k8s/base/scorer-stage1.yaml",
     "    kind: Deployment\n    name: paintbrush-stage1",
     "    kind: Deployment\n    name: paintbrush-stage", "scaleTargetRef"),
    ("HPA metric", "k8s/base/scorer-stage2.yaml",
     "name: paintbrush_scorer_queue_duration_seconds_p90",
     "name: paintbrush_scorer_queue_seconds_p90", "no prometheus-adapter rule"),
    ("PDB selector", "k8s/base/renderer.yaml", "AlwaysAllow\n  selector:\n    matchLabels:\n"
     "      app.kubernetes.io/name: paintbrush\n      app.kubernetes.io/component: renderer\n",
     "AlwaysAllow\n  selector:\n    matchLabels:\n      app.kubernetes.io/name: paintbrush\n",
     "PodDisruptionBudget/paintbrush-renderer: selector matches the pods of 4"),
    ("open renderer", "k8s/base/network-policies.yaml",
     "  ingress:\n    - from:\n        - podSelector:\n            matchLabels:\n"
     "              app.kubernetes.io/name: paintbrush\n"
     "              app.kubernetes.io/component: coordinator\n",
     "  ingress:\n    - from:\n        - podSelector: {}\n", "reachable from"),
    ("policy selector", "k8s/base/network-policies.yaml",
     "      app.kubernetes.io/component: renderer",
     "      app.kubernetes.io/component: renderers", "selects no pod"),
    ("missing edit file", "k8s/batch/edit-job.yaml", "  completions: 3\n", "  completions: 4\n",
     "edit-3.json is not in the mounted ConfigMap"),
    ("bad edit config", "k8s/batch/edits/edit-1.json", '"style": "gold",',
     '"style": "gold",\n  "stlye": "x",', "stlye"),
    ("writable root", "k8s/overlays/gpu/scorers.yaml",
     "      containers:\n        - name: scorer\n",
     "      containers:\n        - name: scorer\n          securityContext:\n"
     "            readOnlyRootFilesystem: false\n", "root filesystem is writable"),
    ("budget over limit", "k8s/overlays/cpu/kustomization.yaml", "RENDERER_MEMORY_BUDGET_MB=1536",
     "RENDERER_MEMORY_BUDGET_MB=4096", "does not fit under the memory limit"),
    ("undefined shell var", "k8s/batch/edit-job.yaml", '--stage2 "${STAGE2}" --quiet',
     '--stage2 "${STAGE_2}" --quiet', "${STAGE_2}, which nothing defines"),
    ("grace period", "k8s/base/renderer.yaml", "terminationGracePeriodSeconds: 35",
     "terminationGracePeriodSeconds: 20", "drains for 25 s"),
    ("startup window", "k8s/overlays/gpu/coordinator.yaml", "failureThreshold: 370",
     "failureThreshold: 100", "wait 3600 s"),
    ("runtime library", "Dockerfile", "      libyaml-cpp0.7 \\\n", "", "libyaml-cpp"),
    ("TLS flag", "k8s/components/tls/kustomization.yaml",
     "value: --tls-client-ca=/etc/paintbrush/tls/ca.crt",
     "value: --tls-client-cas=/etc/paintbrush/tls/ca.crt", "no flag(s) --tls-client-cas"),
    ("client certificate", "k8s/components/tls/kustomization.yaml",
     "      - op: add\n        path: /spec/template/spec/containers/0/args/-\n"
     "        value: --tls-client-cert=/etc/paintbrush/tls/tls.crt\n", "",
     "but this client has no --tls-client-cert"),
    ("key outside Secret", "k8s/components/tls/kustomization.yaml",
     "          mountPath: /etc/paintbrush/tls\n", "          mountPath: /etc/paintbrush/certs\n",
     "not in a mounted Secret volume"),
    ("gRPC probe on TLS", "k8s/components/tls/kustomization.yaml",
     "      - op: remove\n        path: /spec/template/spec/containers/0/startupProbe/grpc\n", "",
     "which speaks plaintext"),
    ("TCP readiness on TLS", "k8s/components/tls/kustomization.yaml",
     "      name: paintbrush-renderer\n    patch: |-\n      - op: add\n"
     "        path: /spec/template/spec/containers/0/readinessProbe/exec\n",
     "      name: paintbrush-renderers\n    patch: |-\n      - op: add\n"
     "        path: /spec/template/spec/containers/0/readinessProbe/exec\n",
     "readinessProbe does not run `paintbrush health`"),
    ("probe flag", "k8s/components/tls/kustomization.yaml",
     "--service=paintbrush.v1.Renderer --timeout-ms=",
     "--service=paintbrush.v1.Renderer --wait-ms=",
     "`paintbrush health` has no flag(s) --wait-ms"),
    ("probe binary", "k8s/components/tls/kustomization.yaml",
     "exec /usr/local/bin/paintbrush health --address=127.0.0.1:50050",
     "exec /usr/bin/paintbrush health --address=127.0.0.1:50050",
     "but the image's binary is /usr/local/bin/paintbrush"),
    ("exec probe port", "k8s/components/tls/kustomization.yaml", "--address=127.0.0.1:50050",
     "--address=127.0.0.1:50051", "port 50051 is not a containerPort"),
    ("probe no client cert", "k8s/components/tls/kustomization.yaml",
     "              --tls-client-cert=/etc/paintbrush/tls/tls.crt\n"
     "              --tls-client-key=/etc/paintbrush/tls/tls.key\n"
     "              --tls-server-name=paintbrush-stage2.",
     "              --tls-server-name=paintbrush-stage2.",
     "startupProbe: Deployment/paintbrush-stage2 requires client certificates"),
    ("probe key unmounted", "k8s/components/tls/kustomization.yaml",
     "--tls-client-key=/etc/paintbrush/tls/tls.key\n              --tls-server-name=paintbrush-r",
     "--tls-client-key=/etc/paintbrush/keys/tls.key\n              --tls-server-name=paintbrush-r",
     "--tls-client-key /etc/paintbrush/keys/tls.key: not in a mounted Secret volume"),
    ("probe server name", "k8s/components/tls/kustomization.yaml",
     "--tls-server-name=paintbrush-stage2.", "--tls-server-name=paintbrush-stage1.",
     "no Service paintbrush-stage1 selects this pod"),
    ("probe timeout", "k8s/components/tls/kustomization.yaml",
     "--service=paintbrush.v1.EditService --timeout-ms=4000",
     "--service=paintbrush.v1.EditService --timeout-ms=5000", "is not above --timeout-ms 5000"),
    ("probe $(VAR)", "k8s/components/tls/kustomization.yaml",
     "paintbrush-coordinator.${POD_NAMESPACE}", "paintbrush-coordinator.$(POD_NAMESPACE)",
     "$(POD_NAMESPACE) stays unexpanded"),
]


def self_test(source_root, binary, renderer, baseline):
    """Each mutation of a copy must add a problem; returns the mutations that did not."""
    failures = []
    with tempfile.TemporaryDirectory(prefix="k8s-selftest-") as root:
        shutil.copytree(os.path.join(source_root, "k8s"), os.path.join(root, "k8s"))
        shutil.copy(os.path.join(source_root, "Dockerfile"), os.path.join(root, "Dockerfile"))
        for what, rel, old, new, phrase in MUTATIONS:
            started = time.time()
            path = os.path.join(root, rel)
            with open(path, encoding="utf-8") as fh:
                original = fh.read()
            if original.count(old) < 1:
                failures.append("%s: the text to mutate is no longer in %s" % (what, rel))
                continue
            with open(path, "w", encoding="utf-8") as fh:
                fh.write(original.replace(old, new, 1))
            # The first tree that reads the file shows the mutation; the rest would only cost
            # renders. Monitoring (adapter rules) and the batch's companion always take part.
            k8s_dir = os.path.join(root, "k8s")
            users = [t for t in TREES if os.path.realpath(path) in
                     set(Renderer._inputs(tree_dir(k8s_dir, t), set()))]
            names = sorted(set(users[:1] + ["monitoring", "batch", BATCH_COMPANION]),
                           key=TREES.index)
            try:
                found, _ = check_all(k8s_dir, os.path.join(root, "Dockerfile"), binary, renderer,
                                     names)
            finally:
                with open(path, "w", encoding="utf-8") as fh:
                    fh.write(original)
            added = [p for p in found if p not in baseline]
            hits = [p for p in added if phrase in p]
            print("%-4s mutation %-20s %4.1f s -> %s" % (
                "ok" if hits else "MISS", what, time.time() - started,
                hits[0] if hits else "(nothing reported)"))
            if not hits:
                failures.append("%s (%s): not reported; new problems: %s" % (what, rel, added))
    return failures


def kustomize_version():
    """The kustomize inside kubectl, e.g. (5, 5, 0); (0,) when it cannot be told."""
    run = subprocess.run(["kubectl", "version", "--client", "-o", "json"], capture_output=True,
                         text=True, timeout=30)
    try:
        text = json.loads(run.stdout).get("kustomizeVersion", "")
    except ValueError:
        return (0,)
    numbers = re.findall(r"\d+", text)
    return tuple(int(n) for n in numbers[:3]) or (0,)


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    default_root = os.path.dirname(os.path.dirname(here))
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--binary", required=True, help="the paintbrush executable")
    parser.add_argument("--shared", required=True, help="the shared folder (k8s-schemas/)")
    parser.add_argument("--root", default=default_root, help="repository root (k8s/, Dockerfile)")
    parser.add_argument("--self-test", action="store_true",
                        help="also check that mutated copies of the manifests are caught")
    opts = parser.parse_args()

    if yaml is None:
        print("SKIP: PyYAML is not installed (Debian: python3-yaml)")
        return SKIP
    if shutil.which("kubectl") is None:
        print("SKIP: kubectl is not installed (needed for `kubectl kustomize`; tools/setup "
              "installs one with kustomize v5)")
        return SKIP
    kustomize = kustomize_version()
    if kustomize < (5,):
        # Debian's kubernetes-client 1.20 bundles kustomize 2, which lacks `labels` and more.
        print("SKIP: kubectl bundles kustomize %s; these kustomizations need v5 or later "
              "(kubectl 1.27+; tools/setup installs one)" % ".".join(map(str, kustomize)))
        return SKIP
    try:
        validator = load_validator(opts.shared)
    except (ImportError, OSError) as exc:  # PyYAML/jsonschema or the shared validator missing
        print("SKIP: cannot load %s/k8s-schemas/validate.py: %s" % (opts.shared, exc))
        return SKIP
    if not os.access(opts.binary, os.X_OK):
        print("FAIL: %s is not an executable (build the paintbrush target)" % opts.binary)
        return 1
    binary = Binary(opts.binary)
    renderer = Renderer(Schemas(validator), validator._K8sLoader)

    start = time.time()
    try:
        problems, trees = check_all(os.path.join(opts.root, "k8s"),
                                    os.path.join(opts.root, "Dockerfile"), binary, renderer)
    except (OSError, subprocess.SubprocessError) as exc:  # e.g. the binary is being relinked
        print("FAIL: cannot run %s or kubectl: %s" % (opts.binary, exc))
        return 1
    width = max([len(name) for name in trees] + [0])
    for name, tree in trees.items():
        print("rendered %-*s %3d objects" % (width, name, len(tree.docs)))
    for line in problems:
        print("FAIL " + line)
    failures = []
    if opts.self_test:
        failures = self_test(opts.root, binary, renderer, set(problems))
        for line in failures:
            print("FAIL self-test: " + line)
        problems = []  # the self-test judges mutations only; the plain run judges the tree
    print("%s in %.1f s: %d problem(s)%s" % (
        "self-test" if opts.self_test else "check", time.time() - start,
        len(problems) + len(failures), "" if problems or failures else ", all good"))
    return 1 if problems or failures else 0


if __name__ == "__main__":
    sys.exit(main())
