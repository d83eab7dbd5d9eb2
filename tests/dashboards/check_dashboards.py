#!/usr/bin/env python3
"""Checks the Grafana dashboard and the Prometheus scrape config against live processes.

    check_dashboards.py --binary build/paintbrush [--root DIR] [--shared DIR] [--self-test]
                        [--keep]

On loopback, in a temporary folder:
  * starts two scorers (stage 1 and 2), a renderer and a coordinator, and a real Prometheus
    (Debian's /usr/bin/prometheus, 1 s scrapes) whose job is the one of
    k8s/dashboards/prometheus.yml with the Kubernetes discovery replaced by static targets
    carrying the same __meta_kubernetes_* labels pod discovery would give, so the relabel rules
    run for real (plus decoy pods that must be dropped, merged or rewritten);
  * waits until every process is an "up" target with the labels namespace, pod and app;
  * runs one short edit (`paintbrush submit --wait`) while Prometheus scrapes;
  * `promtool check metrics` on each process's /metrics, `promtool check config` on the
    k8s config and on the generated one, and checks the counters agree with the edit;
  * for every panel target of k8s/dashboards/paintbrush-dashboard.json (template variables
    substituted) queries Prometheus (instant, or query_range since the edit began for
    expressions with a range selector) and requires a non-empty result with a finite value;
  * fails if an expression names a metric no process exports, if the dashboard's layout,
    data source or variables are broken, or if `kubectl kustomize k8s/dashboards` does not
    package both files verbatim.

--self-test also checks mutated copies (a misspelt metric, a wrong label value, an undefined
variable, a fixed data source, a misspelt variable query; a misspelt annotation and a wrong discovery role; relabel rules
that keep every pod and rename a label, run by a second Prometheus) and fails unless each is
reported.

Exit status: 0 all good, 1 problems (each printed as "FAIL ..."), 77 skipped (a tool missing).
"""

import argparse
import copy
import ctypes
import datetime
import json
import math
import os
import re
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.parse
import urllib.request

try:  # Debian: python3-yaml
    import yaml
except ImportError:
    yaml = None

SKIP = 77
PROMETHEUS = "/usr/bin/prometheus"
PROMTOOL = "/usr/bin/promtool"
NAMESPACE = "paintbrush-local"
# What $__rate_interval becomes: four 1 s scrapes and then some.
RATE_INTERVAL = "10s"
STEPS = 30
BUDGET_MB = 2048  # the fast edit below is estimated at about 1.2 GB
REQUIRED_ROWS = ["Edits", "Scorer pools", "Renderers"]
DATASOURCE_UID = "${DS_PROMETHEUS}"
GRAFANA_BUILTINS = {"__rate_interval", "__interval", "__interval_ms", "__range", "__range_s",
                    "__range_ms"}
# Series Prometheus adds to every target.
SYNTHETIC_METRICS = {"up", "scrape_duration_seconds", "scrape_samples_scraped",
                     "scrape_samples_post_metric_relabeling", "scrape_series_added"}
PROMQL_WORDS = {"and", "or", "unless", "by", "without", "on", "ignoring", "group_left",
                "group_right", "offset", "bool", "inf", "nan"}
# Meta labels of Prometheus' Kubernetes pod discovery (role: pod); <name> is sanitised.
POD_META_LABELS = {
    "__meta_kubernetes_namespace", "__meta_kubernetes_pod_name", "__meta_kubernetes_pod_ip",
    "__meta_kubernetes_pod_container_init", "__meta_kubernetes_pod_container_name",
    "__meta_kubernetes_pod_container_id", "__meta_kubernetes_pod_container_image",
    "__meta_kubernetes_pod_container_port_name", "__meta_kubernetes_pod_container_port_number",
    "__meta_kubernetes_pod_container_port_protocol", "__meta_kubernetes_pod_ready",
    "__meta_kubernetes_pod_phase", "__meta_kubernetes_pod_node_name",
    "__meta_kubernetes_pod_host_ip", "__meta_kubernetes_pod_uid",
    "__meta_kubernetes_pod_controller_kind", "__meta_kubernetes_pod_controller_name"}
POD_META_PREFIXES = ("__meta_kubernetes_pod_label_", "__meta_kubernetes_pod_labelpresent_",
                     "__meta_kubernetes_pod_annotation_",
                     "__meta_kubernetes_pod_annotationpresent_")
# The pod annotations the scrape config reads (docs/metrics.md).
ANNOTATIONS = {"prometheus.io/scrape", "prometheus.io/port", "prometheus.io/path",
               "prometheus.io/scheme"}
KUBERNETES_SD_KEYS = {"role", "api_server", "namespaces", "selectors", "attach_metadata",
                      "kubeconfig_file", "basic_auth", "authorization", "oauth2", "tls_config",
                      "proxy_url", "no_proxy", "proxy_from_environment", "proxy_connect_header",
                      "follow_redirects", "enable_http2"}


def meta_name(annotation):
    """The label discovery makes of a pod annotation (non-alphanumerics become '_')."""
    return "__meta_kubernetes_pod_annotation_" + re.sub(r"[^a-zA-Z0-9_]", "_", annotation)


# --- processes -------------------------------------------------------------------------------
# Loaded before any fork: the child of a threaded parent should only call, not load.
_LIBC = ctypes.CDLL(None)
PR_SET_PDEATHSIG = 1


def _die_with_parent():
    """In the child: get SIGKILL when this script dies, even by SIGKILL (ctest's timeout)."""
    _LIBC.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL))


def scraped_at(stamp):
    """Seconds since the epoch of a target's lastScrape (RFC 3339, nanoseconds cut to micro)."""
    stamp = re.sub(r"(\.\d{6})\d+", r"\1", stamp)
    try:
        return datetime.datetime.fromisoformat(stamp).timestamp()
    except ValueError:
        return 0.0


def http_get(url, timeout=10):
    with urllib.request.urlopen(url, timeout=timeout) as response:
        return response.read().decode("utf-8")


class Processes:
    """The processes this script started; stop() ends all of them (SIGTERM, then SIGKILL)."""

    def __init__(self, work):
        self.work = work
        self.running = []  # (name, Popen, log path)

    def start(self, name, argv, banner):
        """Starts `argv`; with a `banner` regex, waits for a stdout line matching it."""
        log = os.path.join(self.work, name + ".log")
        with open(log, "w") as err:
            proc = subprocess.Popen(argv, stdout=subprocess.PIPE if banner else err, stderr=err,
                                    stdin=subprocess.DEVNULL, text=True,
                                    preexec_fn=_die_with_parent)
        self.running.append((name, proc, log))
        if banner is None:
            return proc, None
        deadline = time.time() + 90
        line = ""
        while time.time() < deadline and proc.poll() is None:
            ready, _, _ = select.select([proc.stdout], [], [], 0.5)
            if ready:
                line = proc.stdout.readline()
                break
        match = re.search(banner, line)
        if not match:
            raise RuntimeError("%s did not start (stdout %r); its log:\n%s"
                               % (name, line, tail(log)))
        # Whatever else it prints goes on being read, so it never blocks on a full pipe.
        threading.Thread(target=proc.stdout.read, daemon=True).start()
        return proc, match

    def stop(self):
        for _, proc, _ in self.running:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        deadline = time.time() + 20
        for _, proc, _ in self.running:
            try:
                proc.wait(max(0.1, deadline - time.time()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        self.running = []

    def logs(self):
        return "\n".join("--- %s (%s)\n%s" % (name, log, tail(log))
                         for name, _, log in self.running)


def tail(path, lines=15):
    try:
        with open(path, errors="replace") as fh:
            return "".join(fh.readlines()[-lines:])
    except OSError:
        return ""


# --- the exposition format -------------------------------------------------------------------
def parse_samples(text):
    """[(name, {label: value}, value)] of a /metrics body."""
    samples = []
    for line in text.splitlines():
        if not line or line.startswith("#"):
            continue
        match = re.match(r"([a-zA-Z_:][a-zA-Z0-9_:]*)(?:\{(.*)\})?\s+(\S+)", line)
        if not match:
            continue
        labels = dict(re.findall(r'([a-zA-Z_][a-zA-Z0-9_]*)="((?:[^"\\]|\\.)*)"',
                                 match.group(2) or ""))
        try:
            value = float(match.group(3))
        except ValueError:
            continue
        samples.append((match.group(1), labels, value))
    return samples


def value_of(samples, name, **labels):
    """Sum of the samples of `name` whose labels include `labels`."""
    return sum(value for sample, have, value in samples
               if sample == name and all(have.get(k) == want for k, want in labels.items()))


# --- PromQL ----------------------------------------------------------------------------------
def metric_names(expr):
    """Metric names an expression selects (identifiers that are not functions, keywords or
    inside label matchers, ranges and grouping clauses)."""
    text = re.sub(r'"(?:[^"\\]|\\.)*"', '""', expr)
    text = re.sub(r"\{[^}]*\}", " ", text)
    text = re.sub(r"\[[^\]]*\]", " ", text)
    text = re.sub(r"\b(by|without|on|ignoring|group_left|group_right)\s*\([^)]*\)", " ", text)
    names = set()
    for match in re.finditer(r"(?<![\w.$])[a-zA-Z_:][a-zA-Z0-9_:]*", text):
        word = match.group(0)
        if word.lower() in PROMQL_WORDS or text[match.end():].lstrip().startswith("("):
            continue
        names.add(word)
    return names


def variables_in(expr):
    return set(re.findall(r"\$\{?([a-zA-Z_][a-zA-Z0-9_]*)", expr))


def substitute(expr, values):
    """Grafana's $var / ${var} / ${var:format} interpolation, for the variables in `values`."""
    def repl(match):
        name = match.group(1) or match.group(2)
        return values.get(name, match.group(0))
    return re.sub(r"\$\{([a-zA-Z_][a-zA-Z0-9_]*)(?::[^}]*)?\}|\$([a-zA-Z_][a-zA-Z0-9_]*)",
                  repl, expr)


class Prometheus:
    def __init__(self, url):
        self.url = url

    def api(self, path, **params):
        url = "%s/api/v1/%s?%s" % (self.url, path, urllib.parse.urlencode(params))
        try:
            body = http_get(url, timeout=20)
        except urllib.error.HTTPError as exc:  # 400/422 carry the PromQL error as JSON
            body = exc.read().decode("utf-8", "replace")
        reply = json.loads(body)
        if reply.get("status") != "success":
            raise ValueError("%s: %s" % (reply.get("errorType"), reply.get("error")))
        return reply["data"]

    def check(self, expr, since):
        """None if `expr` gives at least one finite value, else why not."""
        try:
            if "[" in expr:
                data = self.api("query_range", query=expr, start="%.3f" % since,
                                end="%.3f" % time.time(), step="1")
            else:
                data = self.api("query", query=expr, time="%.3f" % time.time())
        except (ValueError, OSError) as exc:
            return "query error: %s" % exc
        kind, result = data["resultType"], data["result"]
        if kind == "scalar":
            values = [result[1]]
        elif kind == "vector":
            values = [s["value"][1] for s in result]
        elif kind == "matrix":
            values = [v[1] for s in result for v in s["values"]]
        else:
            values = []
        if not result:
            return "empty result"
        if not any(math.isfinite(float(v)) for v in values):
            return "%d series, no finite value (NaN: histogram without observations?)" % len(result)
        return None


# --- the dashboard ---------------------------------------------------------------------------
def all_panels(dashboard):
    for panel in dashboard.get("panels", []):
        yield panel
        for inner in panel.get("panels", []):  # collapsed rows hold their panels
            yield inner


def dashboard_problems(dashboard, exported, prometheus, since):
    """{(panel title, refId, kind): message} for everything wrong with the dashboard."""
    problems = {}
    if not 36 <= dashboard.get("schemaVersion", 0) <= 41:
        problems[("dashboard", "", "schema")] = "schemaVersion %r is not 36..41" % (
            dashboard.get("schemaVersion"))
    variables = {v.get("name"): v for v in dashboard.get("templating", {}).get("list", [])}
    source = variables.get("DS_PROMETHEUS", {})
    if source.get("type") != "datasource" or source.get("query") != "prometheus":
        problems[("dashboard", "", "datasource")] = (
            "templating needs a `DS_PROMETHEUS` variable of type datasource, query prometheus")
    for name, variable in variables.items():
        if variable.get("type") != "query":
            continue
        query = variable.get("query")
        query = query.get("query", "") if isinstance(query, dict) else query or ""
        match = re.fullmatch(r"\s*label_values\(\s*([a-zA-Z_:][a-zA-Z0-9_:]*)\s*,\s*(\w+)\s*\)\s*",
                             query)
        if not match:
            problems[("variable " + name, "", "query")] = (
                "only label_values(metric, label) is checked, not %r" % query)
            continue
        try:
            found = prometheus.api("label/%s/values" % match.group(2),
                                   **{"match[]": match.group(1)})
        except (ValueError, OSError) as exc:
            found = ["query error: %s" % exc]
        if match.group(1) not in exported or (name == "namespace" and NAMESPACE not in found):
            problems[("variable " + name, "", "query")] = "%s gives %s" % (query, found)
    values = {name: NAMESPACE if name == "namespace" else ".*" for name in variables}
    values.update({name: RATE_INTERVAL for name in GRAFANA_BUILTINS})
    rows = [p.get("title") for p in all_panels(dashboard) if p.get("type") == "row"]
    for title in REQUIRED_ROWS:
        if title not in rows:
            problems[("dashboard", "", "row " + title)] = "no row %r (rows: %s)" % (title, rows)

    ids, cells = set(), {}
    for panel in all_panels(dashboard):
        title = panel.get("title", "?")
        if panel.get("id") in ids:
            problems[(title, "", "id")] = "panel id %r is used twice" % panel.get("id")
        ids.add(panel.get("id"))
        grid = panel.get("gridPos", {})
        x, y, w, h = (grid.get(k, -1) for k in ("x", "y", "w", "h"))
        if min(x, y) < 0 or w <= 0 or h <= 0 or x + w > 24:
            problems[(title, "", "grid")] = "gridPos %r is outside the 24-column grid" % grid
        for cx in range(max(x, 0), max(x, 0) + max(w, 0)):
            for cy in range(max(y, 0), max(y, 0) + max(h, 0)):
                if (cx, cy) in cells:
                    problems[(title, "", "grid")] = "overlaps panel %r" % cells[(cx, cy)]
                cells[(cx, cy)] = title
        if panel.get("type") == "row":
            continue
        if (panel.get("datasource") or {}).get("uid") != DATASOURCE_UID:
            problems[(title, "", "datasource")] = (
                "panel data source %r is not %s" % (panel.get("datasource"), DATASOURCE_UID))
        targets = panel.get("targets") or []
        if not targets:
            problems[(title, "", "targets")] = "panel has no query"
        for target in targets:
            ref, expr = target.get("refId", "?"), target.get("expr", "")
            if (target.get("datasource") or {}).get("uid") != DATASOURCE_UID:
                problems[(title, ref, "datasource")] = "target data source is not " + DATASOURCE_UID
            unknown = variables_in(expr) - set(variables) - GRAFANA_BUILTINS
            if unknown:
                problems[(title, ref, "variable")] = "undefined variable(s) %s in %s" % (
                    sorted(unknown), expr)
            missing = sorted(metric_names(expr) - exported - SYNTHETIC_METRICS)
            if missing:
                problems[(title, ref, "metric")] = "no process exports %s (in %s)" % (
                    missing, expr)
            query = substitute(expr, values)
            why = prometheus.check(query, since)
            if why:
                problems[(title, ref, "query")] = "%s: %s" % (why, query)
    return problems


# --- the scrape config -----------------------------------------------------------------------
def scrape_config_problems(config, manifests_dir):
    """What `promtool` of a build without Kubernetes discovery cannot check: the
    kubernetes_sd_configs blocks, the meta labels the relabel rules read, and that the pods in
    the manifests carry the annotations the rules expect."""
    problems = []
    jobs = config.get("scrape_configs") or []
    job = next((j for j in jobs if j.get("job_name") == "paintbrush"), None)
    if job is None:
        return ["prometheus.yml: no scrape_configs job named `paintbrush`"]
    for i, sd in enumerate(job.get("kubernetes_sd_configs") or []):
        unknown = sorted(set(sd) - KUBERNETES_SD_KEYS)
        if unknown:
            problems.append("prometheus.yml: kubernetes_sd_configs[%d]: unknown field(s) %s"
                            % (i, unknown))
        if sd.get("role") != "pod":
            problems.append("prometheus.yml: kubernetes_sd_configs[%d].role is %r, not pod"
                            % (i, sd.get("role")))
    if not job.get("kubernetes_sd_configs"):
        problems.append("prometheus.yml: job paintbrush has no kubernetes_sd_configs")
    read = set()
    for i, rule in enumerate(job.get("relabel_configs") or []):
        for label in rule.get("source_labels") or []:
            if not label.startswith("__meta_"):
                continue
            read.add(label)
            if label not in POD_META_LABELS and not label.startswith(POD_META_PREFIXES):
                problems.append("prometheus.yml: relabel_configs[%d] reads %s, which pod "
                                "discovery does not set" % (i, label))
            if label.startswith("__meta_kubernetes_pod_annotation_") and label not in {
                    meta_name(a) for a in ANNOTATIONS}:
                problems.append("prometheus.yml: relabel_configs[%d] reads %s, not one of the "
                                "documented annotations %s" % (i, label, sorted(ANNOTATIONS)))
    for annotation in ("prometheus.io/scrape", "prometheus.io/port"):
        if meta_name(annotation) not in read:
            problems.append("prometheus.yml: no relabel rule reads the %s annotation" % annotation)
    if not os.path.isdir(manifests_dir):
        return problems
    # Every pod template that opts in must say where its metrics are.
    for name in sorted(os.listdir(manifests_dir)):
        if not name.endswith(".yaml"):
            continue
        with open(os.path.join(manifests_dir, name)) as fh:
            docs = [d for d in yaml.safe_load_all(fh) if isinstance(d, dict)]
        for doc in docs:
            template = (doc.get("spec") or {}).get("template") or {}
            meta = template.get("metadata") or {}
            notes = meta.get("annotations") or {}
            if notes.get("prometheus.io/scrape") != "true":
                continue
            where = "%s: %s %s" % (name, doc.get("kind"), (doc.get("metadata") or {}).get("name"))
            ports = {str(p.get("containerPort")) for c in
                     (template.get("spec") or {}).get("containers") or []
                     for p in c.get("ports") or []}
            if str(notes.get("prometheus.io/port")) not in ports:
                problems.append("%s: prometheus.io/port %r is not a containerPort (%s)"
                                % (where, notes.get("prometheus.io/port"), sorted(ports)))
            if "app.kubernetes.io/component" not in (meta.get("labels") or {}):
                problems.append("%s: no app.kubernetes.io/component label (the `app` label)"
                                % where)
    return problems


def promtool_check_config(path, work):
    """promtool's verdict on `path`. Debian builds Prometheus without Kubernetes discovery; then
    the config is checked again with those blocks swapped for (empty) file discovery."""
    run = subprocess.run([PROMTOOL, "check", "config", path], capture_output=True, text=True,
                         timeout=60)
    output = run.stdout + run.stderr
    if run.returncode == 0:
        return None, ""
    if "field kubernetes_sd_configs not found" not in output:
        return output.strip(), ""
    with open(path) as fh:
        config = yaml.safe_load(fh)
    targets = os.path.join(work, "no-targets.json")
    with open(targets, "w") as fh:
        fh.write("[]")
    for job in config.get("scrape_configs") or []:
        if job.pop("kubernetes_sd_configs", None) is not None:
            job["file_sd_configs"] = [{"files": [targets]}]
    swapped = os.path.join(work, "prometheus-no-k8s.yml")
    with open(swapped, "w") as fh:
        json.dump(config, fh)
    run = subprocess.run([PROMTOOL, "check", "config", swapped], capture_output=True, text=True,
                         timeout=60)
    note = "promtool lacks kubernetes_sd_configs (Debian build); checked the rest"
    return (None if run.returncode == 0 else (run.stdout + run.stderr).strip()), note


def local_config(k8s_config, pods, decoys):
    """The k8s job with pod discovery replaced by static targets carrying its meta labels."""
    job = copy.deepcopy(next(j for j in k8s_config["scrape_configs"]
                             if j.get("job_name") == "paintbrush"))
    job.pop("kubernetes_sd_configs", None)
    job["static_configs"] = [{"targets": [t["address"]], "labels": t["meta"]}
                             for t in pods + decoys]
    return {"global": {"scrape_interval": "1s", "scrape_timeout": "1s",
                       "evaluation_interval": "1s"},
            "scrape_configs": [job]}


def pod_meta(namespace, pod, component, ip, port, metrics_port, phase="Running", scrape="true"):
    meta = {"__meta_kubernetes_namespace": namespace, "__meta_kubernetes_pod_name": pod,
            "__meta_kubernetes_pod_ip": ip, "__meta_kubernetes_pod_phase": phase,
            "__meta_kubernetes_pod_container_port_number": str(port),
            "__meta_kubernetes_pod_label_app_kubernetes_io_name": "paintbrush",
            "__meta_kubernetes_pod_label_app_kubernetes_io_component": component,
            meta_name("prometheus.io/path"): "/metrics",
            meta_name("prometheus.io/port"): str(metrics_port)}
    if scrape is not None:
        meta[meta_name("prometheus.io/scrape")] = scrape
    host = "[%s]" % ip if ":" in ip else ip
    return {"address": "%s:%d" % (host, port), "meta": meta}


# --- the run ---------------------------------------------------------------------------------
class Run:
    """The live setup: processes, their scrapes and Prometheus after one edit."""

    def __init__(self, opts, work, procs):
        self.opts, self.work, self.procs = opts, work, procs
        self.problems = []
        self.notes = []

    def start_cluster(self):
        b = self.opts.binary
        loop = ["--host", "127.0.0.1", "--port", "0", "--metrics-port", "0", "--grace-seconds", "2"]
        banner = r"listening on (\S+) metrics (\S+)"
        self.endpoints = {}  # pod -> (component, grpc address, metrics address)
        for pod, argv in [
                ("scorer-stage1-0", ["scorer", "--stage", "1", "--resolution", "32"]),
                ("scorer-stage2-0", ["scorer", "--stage", "2", "--resolution", "128",
                                     "--lower-resolution", "32"]),
                ("renderer-0", ["renderer", "--memory-budget-mb", str(BUDGET_MB)])]:
            _, match = self.procs.start(pod, [b] + argv + loop, banner)
            self.endpoints[pod] = (argv[0], match.group(1), match.group(2))
        _, match = self.procs.start("coordinator-0", [
            b, "coordinator", "--data", os.path.join(self.work, "data"),
            "--renderers", self.endpoints["renderer-0"][1],
            "--stage1", self.endpoints["scorer-stage1-0"][1],
            "--stage2", self.endpoints["scorer-stage2-0"][1]] + loop, banner)
        self.endpoints["coordinator-0"] = ("coordinator", match.group(1), match.group(2))

    def start_prometheus(self, k8s_config, tag):
        """A Prometheus scraping the processes and decoys with the k8s job's relabel rules."""
        pods, decoys = [], []
        for pod, (component, grpc, metrics) in sorted(self.endpoints.items()):
            port, metrics_port = int(grpc.rsplit(":", 1)[1]), int(metrics.rsplit(":", 1)[1])
            # Pod discovery gives one target per container port; both must become one.
            for container_port in (port, metrics_port):
                pods.append(pod_meta(NAMESPACE, pod, component, "127.0.0.1", container_port,
                                     metrics_port))
        coordinator_metrics = int(self.endpoints["coordinator-0"][2].rsplit(":", 1)[1])
        decoys = [
            pod_meta(NAMESPACE, "decoy-unannotated", "scorer", "127.0.0.1", 1, coordinator_metrics,
                     scrape=None),
            pod_meta(NAMESPACE, "decoy-opted-out", "scorer", "127.0.0.1", 1, coordinator_metrics,
                     scrape="false"),
            pod_meta(NAMESPACE, "decoy-finished", "batch-edit", "127.0.0.1", 1,
                     coordinator_metrics, phase="Succeeded"),
            # Scraped (and down: nothing listens on [::1]) in its own namespace, so the dashboard
            # does not see it; only its rewritten address is checked.
            pod_meta("decoy", "decoy-ipv6", "decoy", "::1", 1, coordinator_metrics),
        ]
        config = local_config(k8s_config, pods, decoys)
        path = os.path.join(self.work, "prometheus-%s.yml" % tag)
        with open(path, "w") as fh:
            json.dump(config, fh, indent=1)  # JSON is YAML
        why, _ = promtool_check_config(path, self.work)
        if why:
            self.problems.append("promtool check config %s: %s" % (path, why))
        # Port 0, read back from Prometheus' own "Listening on" log line: no port is picked
        # before it binds, so none can be taken in between.
        name = "prometheus-" + tag
        proc, _ = self.procs.start(name, [
            PROMETHEUS, "--config.file=" + path,
            "--storage.tsdb.path=" + os.path.join(self.work, "tsdb-" + name),
            "--web.listen-address=127.0.0.1:0", "--log.level=info"], None)
        log = os.path.join(self.work, name + ".log")
        url = None
        deadline = time.time() + 60
        while time.time() < deadline and proc.poll() is None:
            if url is None:
                with open(log, errors="replace") as fh:
                    bound = re.search(r'msg="Listening on" address=127\.0\.0\.1:(\d+)', fh.read())
                if bound:
                    url = "http://127.0.0.1:" + bound.group(1)
            if url is not None:
                try:
                    http_get(url + "/-/ready", timeout=2)
                    return Prometheus(url)
                except OSError:
                    pass
            time.sleep(0.3)
        raise RuntimeError("Prometheus did not become ready:\n" + self.procs.logs())

    def target_problems(self, prometheus, wait_s=45):
        """Waits until every process is one "up" target; then checks labels and the decoys."""
        problems = []
        expected = {pod: "127.0.0.1:" + m.rsplit(":", 1)[1]
                    for pod, (_, _, m) in self.endpoints.items()}
        deadline = time.time() + wait_s
        while True:
            active = prometheus.api("targets", state="active")["activeTargets"]
            by_pod = {}
            for target in active:
                by_pod.setdefault(target["labels"].get("pod"), []).append(target)
            up = {pod for pod in expected
                  if [t["health"] for t in by_pod.get(pod, [])] == ["up"]}
            if up == set(expected) or time.time() > deadline:
                break
            time.sleep(0.5)
        for pod, address in sorted(expected.items()):
            targets = by_pod.get(pod, [])
            if len(targets) != 1:
                problems.append("targets: pod %s is %d active targets, want 1 (merged)"
                                     % (pod, len(targets)))
                continue
            target = targets[0]
            labels = target["labels"]
            want = {"namespace": NAMESPACE, "pod": pod, "app": self.endpoints[pod][0],
                    "instance": address}
            got = {k: labels.get(k) for k in want}
            if got != want:
                problems.append("targets: %s has labels %s, want %s" % (pod, got, want))
            if target["health"] != "up":
                problems.append("targets: %s is %s: %s" % (
                    pod, target["health"], target.get("lastError")))
        for pod in ("decoy-unannotated", "decoy-opted-out", "decoy-finished"):
            if pod in by_pod:
                problems.append("targets: %s is scraped; the relabel rules must drop it" % pod)
        ipv6 = [t["scrapeUrl"] for t in by_pod.get("decoy-ipv6", [])]
        want = "http://[::1]:%s/metrics" % self.endpoints["coordinator-0"][2].rsplit(":", 1)[1]
        if ipv6 != [want]:
            problems.append("targets: the IPv6 pod is scraped at %s, want [%s]" % (ipv6, want))
        return problems

    def run_edit(self):
        self.edit_started = time.time()
        coordinator = self.endpoints["coordinator-0"][1]
        try:
            run = subprocess.run([self.opts.binary, "submit", "--coordinator", coordinator,
                                  "--preset", "fast", "--steps", str(STEPS), "--wait", "--quiet"],
                                 capture_output=True, text=True, timeout=200,
                                 preexec_fn=_die_with_parent)
        except subprocess.TimeoutExpired:
            raise RuntimeError("the edit did not finish in 200 s:\n" + self.procs.logs())
        if run.returncode != 0:
            raise RuntimeError("paintbrush submit --wait exited %d: %s\n%s" % (
                run.returncode, (run.stdout + run.stderr).strip(), self.procs.logs()))
        # Prometheus has seen the end once the job table's gauge says so (1 s refresh + scrape).
        deadline = time.time() + 20
        query = 'paintbrush_coordinator_edits{state="succeeded"} == 1'
        while time.time() < deadline and not self.prometheus.api("query", query=query)["result"]:
            time.sleep(0.5)
        # ... and has scraped every process once more since, so the scorer and renderer totals
        # it holds are the final ones.
        seen_end = time.time()
        while time.time() < deadline:
            targets = self.prometheus.api("targets", state="active")["activeTargets"]
            up = [t for t in targets if t["health"] == "up"]
            if up and all(scraped_at(t["lastScrape"]) > seen_end for t in up):
                break
            time.sleep(0.5)

    def scrape(self):
        """Each process's /metrics: promtool's lint, the names, and values the edit implies."""
        self.exported = set()
        self.samples = {}
        for pod, (_, _, metrics) in sorted(self.endpoints.items()):
            text = http_get("http://%s/metrics" % metrics)
            lint = subprocess.run([PROMTOOL, "check", "metrics"], input=text, capture_output=True,
                                  text=True, timeout=60)
            if lint.returncode != 0:
                self.problems.append("promtool check metrics (%s): %s" % (
                    pod, (lint.stdout + lint.stderr).strip()))
            self.samples[pod] = parse_samples(text)
            self.exported |= {name for name, _, _ in self.samples[pod]}
        self.check_values()

    def check_values(self):
        """What one succeeded edit of STEPS steps must have left in the counters."""
        expect = [  # (process, metric, labels, value)
            ("coordinator-0", "paintbrush_coordinator_steps_total", {}, STEPS),
            ("coordinator-0", "paintbrush_coordinator_step_duration_seconds_count", {}, STEPS),
            ("coordinator-0", "paintbrush_coordinator_edits_submitted_total", {}, 1),
            ("coordinator-0", "paintbrush_coordinator_edits", {"state": "succeeded"}, 1),
            ("coordinator-0", "paintbrush_coordinator_running_edits", {}, 0),
            ("coordinator-0", "paintbrush_coordinator_renderer_failovers_total", {}, 0),
            ("coordinator-0", "paintbrush_coordinator_requests_total",
             {"method": "Submit", "code": "OK"}, 1),
            ("coordinator-0", "paintbrush_coordinator_request_duration_seconds_count",
             {"method": "Submit"}, 1),
            ("renderer-0", "paintbrush_renderer_requests_total", {"method": "Open", "code": "OK"},
             1),
            ("renderer-0", "paintbrush_renderer_edits", {}, 0),  # closed at the end
            ("renderer-0", "paintbrush_renderer_memory_charged_bytes", {}, 0),
            ("renderer-0", "paintbrush_renderer_memory_budget_bytes", {}, BUDGET_MB << 20),
        ]
        at_least_one = [
            ("renderer-0", "paintbrush_renderer_requests_total", {"method": "Apply", "code": "OK"}),
        ]
        for stage in (1, 2):
            pod = "scorer-stage%d-0" % stage
            answered = value_of(self.samples[pod], "paintbrush_scorer_requests_total")
            expect += [
                (pod, "paintbrush_scorer_request_duration_seconds_count", {}, answered),
                (pod, "paintbrush_scorer_pending_requests", {}, 0),
            ]
            at_least_one += [
                (pod, "paintbrush_scorer_requests_total", {"code": "OK", "stage": str(stage)}),
                ("coordinator-0", "paintbrush_coordinator_stage_fanout_duration_seconds_count",
                 {"stage": str(stage)}),
            ]
        for pod, name, labels, want in expect:
            got = value_of(self.samples[pod], name, **labels)
            if got != want:
                self.problems.append("values: %s %s%s is %g after one %d-step edit, want %g"
                                     % (pod, name, labels or "", got, STEPS, want))
        for pod, name, labels in at_least_one:
            if value_of(self.samples[pod], name, **labels) < 1:
                self.problems.append("values: %s %s%s is 0 after one edit" % (pod, name, labels))

    def check_dashboard(self, dashboard):
        return dashboard_problems(dashboard, self.exported, self.prometheus,
                                  self.edit_started - 2)


def check_kustomization(root, dashboard_path, config_path, shared):
    """`kubectl kustomize k8s/dashboards` packages both files verbatim, schema-valid."""
    if shutil.which("kubectl") is None:
        return [], "kubectl missing: k8s/dashboards/kustomization.yaml not rendered"
    run = subprocess.run(["kubectl", "kustomize", os.path.join(root, "k8s", "dashboards")],
                         capture_output=True, text=True, timeout=120)
    if run.returncode != 0:
        return ["kubectl kustomize k8s/dashboards: " + run.stderr.strip()], ""
    problems = []
    docs = [d for d in yaml.safe_load_all(run.stdout) if d]
    data = {}
    for doc in docs:
        if doc.get("kind") == "ConfigMap":
            data.update(doc.get("data") or {})
    for key, path in (("paintbrush-dashboard.json", dashboard_path),
                      ("prometheus.yml", config_path)):
        with open(path) as fh:
            if data.get(key) != fh.read():
                problems.append("kustomize k8s/dashboards: no ConfigMap key %s with %s verbatim"
                                % (key, path))
    validator = os.path.join(shared, "k8s-schemas", "validate.py") if shared else ""
    if validator and os.path.isfile(validator):
        check = subprocess.run([sys.executable, validator, "--fail-on-skip", "-"],
                               input=run.stdout, capture_output=True, text=True, timeout=120)
        if check.returncode != 0:
            problems.append("kustomize k8s/dashboards: schema: " + check.stdout.strip())
    return problems, ""


# --- the self-test ---------------------------------------------------------------------------
def find_target(dashboard, title, needle):
    for panel in all_panels(dashboard):
        if panel.get("title") == title:
            for target in panel.get("targets") or []:
                if needle in target.get("expr", ""):
                    return panel, target
    raise KeyError("self-test: no panel %r with %r; update the mutations" % (title, needle))


def dashboard_mutations(dashboard):
    """[(name, mutated copy, keys that must be reported, keys that may be)]."""
    mutations = []

    def mutate(name, title, needle, change, must, panel_level=False):
        copied = copy.deepcopy(dashboard)
        panel, target = find_target(copied, title, needle)
        change(panel, target)
        ref = target["refId"]
        keys = {(title, "" if panel_level else ref, kind) for kind in must}
        allowed = {(title, r, k) for r in ("", ref)
                   for k in ("metric", "query", "variable", "datasource")}
        mutations.append((name, copied, keys, allowed))

    def replace(old, new):
        def change(_, target):
            target["expr"] = target["expr"].replace(old, new)
        return change

    mutate("misspelt metric", "Steps/s", "paintbrush_coordinator_steps_total",
           replace("paintbrush_coordinator_steps_total", "paintbrush_coordinator_step_total"),
           ["metric", "query"])
    mutate("wrong label value", "Render / Apply duration p90", "Render|Apply",
           replace("Render|Apply", "render|apply"), ["query"])
    mutate("undefined variable", "Edits held", "$namespace",
           replace("$namespace", "$namspace"), ["variable", "query"])

    def fixed_source(panel, _):
        panel["datasource"] = {"type": "prometheus", "uid": "prometheus"}
    mutate("fixed data source", "Queued edits", "queue_length", fixed_source, ["datasource"],
           panel_level=True)

    copied = copy.deepcopy(dashboard)
    for variable in copied["templating"]["list"]:
        if variable.get("name") == "namespace":
            variable["query"]["query"] = "label_values(paintbrush_build_inf, namespace)"
    key = ("variable namespace", "", "query")
    mutations.append(("misspelt variable query", copied, {key}, {key}))
    return mutations


def self_test(run, dashboard, k8s_config, root, baseline):
    failures = []
    for name, mutated, must, allowed in dashboard_mutations(dashboard):
        found = run.check_dashboard(mutated)
        new = set(found) - set(baseline)
        if not must <= new:
            failures.append("%s: not reported as %s (reported: %s)" % (
                name, sorted(must - new), sorted(new)))
        if new - allowed:
            failures.append("%s: also reported unrelated %s" % (name, sorted(new - allowed)))
        for key in sorted(new & must):
            print("caught %-20s %s" % (name + ":", found[key]))
    broken = copy.deepcopy(k8s_config)
    job = broken["scrape_configs"][0]
    for rule in job["relabel_configs"]:
        rule["source_labels"] = [label.replace("prometheus_io_port", "prometheus_io_prot")
                                 for label in rule.get("source_labels") or []]
    job["kubernetes_sd_configs"][0]["role"] = "pods"
    found = scrape_config_problems(broken, os.path.join(root, "k8s", "base"))
    for want in ("prometheus_io_prot", "role is 'pods'", "prometheus.io/port annotation"):
        if not any(want in line for line in found):
            failures.append("scrape config mutation %r not reported (reported: %s)" % (want, found))
    for line in found:
        print("caught scrape config:   %s" % line)
    # Live: without the keep rule the opted-out decoys are scraped; a renamed label is noticed.
    broken = copy.deepcopy(k8s_config)
    rules = broken["scrape_configs"][0]["relabel_configs"]
    rules[:] = [r for r in rules if r.get("action") != "keep"]
    for rule in rules:
        if rule.get("target_label") == "namespace":
            rule["target_label"] = "kubernetes_namespace"
    found = run.target_problems(run.start_prometheus(broken, "mutated"), wait_s=15)
    for want in ("decoy-unannotated is scraped", "decoy-opted-out is scraped", "has labels"):
        if not any(want in line for line in found):
            failures.append("relabel mutation: %r not reported (reported: %s)" % (want, found))
    for line in found:
        print("caught relabel rules:   %s" % line)
    return failures


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--binary", required=True, help="the paintbrush executable")
    parser.add_argument("--root", default=os.path.dirname(os.path.dirname(here)),
                        help="repository root (k8s/dashboards/)")
    parser.add_argument("--shared", default=None,
                        help="the shared folder (k8s-schemas/); default ROOT/../shared")
    parser.add_argument("--self-test", action="store_true",
                        help="check that mutated copies of the dashboard and config are caught")
    parser.add_argument("--keep", action="store_true", help="keep the temporary folder")
    opts = parser.parse_args()
    opts.binary = os.path.abspath(opts.binary)
    shared = opts.shared or os.path.join(os.path.dirname(os.path.abspath(opts.root)), "shared")

    if yaml is None:
        print("SKIP: PyYAML is not installed (Debian: python3-yaml)")
        return SKIP
    for tool in (PROMETHEUS, PROMTOOL):
        if not os.access(tool, os.X_OK):
            print("SKIP: %s is not installed (Debian: prometheus)" % tool)
            return SKIP
    if not os.access(opts.binary, os.X_OK):
        print("FAIL: %s is not an executable (build the paintbrush target)" % opts.binary)
        return 1
    dashboard_path = os.path.join(opts.root, "k8s", "dashboards", "paintbrush-dashboard.json")
    config_path = os.path.join(opts.root, "k8s", "dashboards", "prometheus.yml")
    try:
        with open(dashboard_path) as fh:
            dashboard = json.load(fh)
        with open(config_path) as fh:
            k8s_config = yaml.safe_load(fh)
    except (OSError, ValueError, yaml.YAMLError) as exc:
        print("FAIL: %s" % exc)
        return 1

    # Signals end the script through `finally`, which stops every process it started.
    def interrupted(signum, _):
        print("FAIL: interrupted by signal %d; stopping the processes" % signum, flush=True)
        raise SystemExit(128 + signum)
    for signum in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        signal.signal(signum, interrupted)

    start = time.time()
    work = tempfile.mkdtemp(prefix="pb_dashboards_")
    procs = Processes(work)
    run = Run(opts, work, procs)
    failures, problems = [], []
    try:
        why, note = promtool_check_config(config_path, work)
        if why:
            run.problems.append("promtool check config %s: %s" % (config_path, why))
        if note:
            run.notes.append(note)
        run.problems += scrape_config_problems(k8s_config, os.path.join(opts.root, "k8s", "base"))
        found, note = check_kustomization(opts.root, dashboard_path, config_path, shared)
        run.problems += found
        if note:
            run.notes.append(note)
        try:
            run.start_cluster()
            run.prometheus = run.start_prometheus(k8s_config, "local")
            run.problems += run.target_problems(run.prometheus)
            run.run_edit()
            run.scrape()
        except (RuntimeError, OSError, ValueError, subprocess.SubprocessError) as exc:
            print("FAIL: %s" % exc)
            return 1
        found = run.check_dashboard(dashboard)
        targets = sum(len(p.get("targets") or []) for p in all_panels(dashboard))
        print("queried %d dashboard expressions (%d panels)" % (
            targets, sum(1 for p in all_panels(dashboard) if p.get("type") != "row")))
        problems = run.problems + ["dashboard: %s / %s: %s" % (k[0], k[1] or "-", v)
                                   for k, v in sorted(found.items())]
        for line in run.notes:
            print("note: " + line)
        for line in problems:
            print("FAIL " + line)
        if opts.self_test:
            try:
                failures = self_test(run, dashboard, k8s_config, opts.root, found)
            except (RuntimeError, OSError, ValueError, subprocess.SubprocessError) as exc:
                failures = ["cannot run: %s" % exc]
            for line in failures:
                print("FAIL self-test: " + line)
            problems = []  # the self-test judges the mutations; the plain run the files
    finally:
        procs.stop()
        if opts.keep:
            print("kept " + work)
        else:
            shutil.rmtree(work, ignore_errors=True)
    print("%s in %.1f s: %d problem(s)%s" % (
        "self-test" if opts.self_test else "check", time.time() - start,
        len(problems) + len(failures), "" if problems or failures else ", all good"))
    return 1 if problems or failures else 0


if __name__ == "__main__":
    sys.exit(main())
