#!/usr/bin/env python3
"""The deploy/ files agree with the server they deploy (no cluster needed).

Kubernetes is not in Debian 12, so the manifests are checked, not applied:
every YAML file parses; the StatefulSet's probes, port, node id, volumes and
grace period fit deltamapd (its --help lists every DELTAMAP_* variable the
files set); the PodDisruptionBudget, anti-affinity and headless Service
select the group's pods; the proxy's ConfigMap is made of the files HAProxy
loads and every ${VAR} they use is set; and every route the proxies' rules
name (nginx regexes, HAProxy path matches and health checks) exists in
docs/openapi.yaml.

    manifests_test.py REPO DELTAMAPD
"""

import os
import re
import subprocess
import sys

import yaml

REPO, DELTAMAPD = sys.argv[1], sys.argv[2]
D = os.path.join(REPO, "deploy")
FAILS = []
CHECKS = 0


def check(cond, what):
    global CHECKS
    CHECKS += 1
    print(("ok   " if cond else "FAIL ") + what)
    if not cond:
        FAILS.append(what)


def load_all(path):
    with open(path) as f:
        return [d for d in yaml.safe_load_all(f) if d]


def read(path):
    with open(path) as f:
        return f.read()


HELP = subprocess.run([DELTAMAPD, "--help"], capture_output=True, text=True, check=True).stdout
ENV_VARS = set(re.findall(r"env (DELTAMAP_[A-Z_]+)", HELP))
DEFAULTS = dict(re.findall(r"env (DELTAMAP_[A-Z_]+), default '([^']*)'", HELP))

# Concrete samples of every OpenAPI path, for matching the proxies' rules.
SPEC = yaml.safe_load(read(os.path.join(REPO, "docs", "openapi.yaml")))
SAMPLES = {}
for tmpl, ops in SPEC["paths"].items():
    sample = tmpl.replace("{map}", "m").replace("{traverse}", "t").replace("{id}", "m~n~0f")
    SAMPLES[sample] = {k.upper() for k in ops if k != "parameters"}


def yaml_files():
    for root, _, files in os.walk(D):
        for f in files:
            if f.endswith((".yaml", ".yml")):
                yield os.path.join(root, f)


def test_everything_parses():
    for p in sorted(yaml_files()):
        try:
            docs = load_all(p)
            check(len(docs) > 0, "%s parses (%d documents)" % (os.path.relpath(p, REPO), len(docs)))
        except yaml.YAMLError as e:
            check(False, "%s parses: %s" % (os.path.relpath(p, REPO), e))


def env_of(container):
    return {e["name"]: e for e in container.get("env", [])}


def test_group():
    docs = load_all(os.path.join(D, "kubernetes", "group-g1.yaml"))
    by_kind = {d["kind"]: d for d in docs}
    sts, svc, pdb = by_kind["StatefulSet"], by_kind["Service"], by_kind["PodDisruptionBudget"]
    labels = sts["spec"]["template"]["metadata"]["labels"]
    sel = sts["spec"]["selector"]["matchLabels"]
    check(all(labels.get(k) == v for k, v in sel.items()), "the StatefulSet selects its own pods")
    check(svc["spec"].get("clusterIP") == "None" and sts["spec"]["serviceName"] == svc["metadata"]["name"],
          "a headless Service names the pods (serviceName %s)" % svc["metadata"]["name"])
    check(svc["spec"]["selector"] == sel, "the Service selects the group's pods")
    check(pdb["spec"]["selector"]["matchLabels"] == sel and pdb["spec"].get("maxUnavailable") == 1,
          "the PodDisruptionBudget keeps all but one pod of the group")
    anti = sts["spec"]["template"]["spec"]["affinity"]["podAntiAffinity"]
    terms = anti["requiredDuringSchedulingIgnoredDuringExecution"]
    check(terms[0]["labelSelector"]["matchLabels"] == sel and terms[0]["topologyKey"] == "kubernetes.io/hostname",
          "anti-affinity puts the group's pods on different hosts")
    pod = sts["spec"]["template"]["spec"]
    c = pod["containers"][0]
    env = env_of(c)
    for v in sorted(k for k in env if k.startswith("DELTAMAP_")):
        check(v in ENV_VARS, "%s is a deltamapd setting (deltamapd --help)" % v)
    fields = {k: e.get("valueFrom", {}).get("fieldRef", {}).get("fieldPath") for k, e in env.items()}
    check(fields.get("POD_NAME") == "metadata.name" and env["DELTAMAP_NODE_ID"].get("value") == "$(POD_NAME)",
          "DELTAMAP_NODE_ID is the pod name (session ids name the pod)")
    check(c.get("command") == ["/usr/local/bin/deltamapd"] and not c.get("args")
          and "DELTAMAP_FOLLOW" not in env and env["DELTAMAP_GROUP"]["value"] == sts["metadata"]["labels"]["group"],
          "every pod runs the same arguments: a member of group %s, its role from the etcd lease, not the ordinal"
          % env["DELTAMAP_GROUP"]["value"])
    check(env["DELTAMAP_ADVERTISE"]["value"] == "$(POD_NAME).%s.$(POD_NAMESPACE).svc.cluster.local:8080"
          % svc["metadata"]["name"] and fields.get("POD_NAMESPACE") == "metadata.namespace",
          "each pod advertises its fully qualified name (no search domains needed)")
    check(env["DELTAMAP_BACKUP_TRANSFER"]["value"] == "http"
          and env["DELTAMAP_BACKUP_DIR"]["value"].startswith(env["DELTAMAP_DATA_DIR"]["value"] + "/"),
          "backups live on each pod's own volume and reach followers over HTTP (no ReadWriteMany)")
    pre = " ".join(c["lifecycle"]["preStop"]["exec"]["command"])
    check("PUT" in pre and "/v1/admin/drain" in pre and "PUT" in SAMPLES.get("/v1/admin/drain", ()),
          "preStop drains the pod (PUT /v1/admin/drain) before SIGTERM")
    psc, csc = pod["securityContext"], c["securityContext"]
    check(psc.get("runAsNonRoot") and psc.get("seccompProfile", {}).get("type") == "RuntimeDefault"
          and csc.get("allowPrivilegeEscalation") is False and csc.get("capabilities", {}).get("drop") == ["ALL"],
          "the security context meets Pod Security restricted")
    lim = c["resources"]["limits"]["memory"]
    check(lim.endswith("Gi") and int(lim[:-2]) >= int(c["resources"]["requests"]["memory"][:-2]),
          "a memory limit at or above the request (%s)" % lim)
    port = int(env["DELTAMAP_LISTEN"]["value"].rsplit(":", 1)[1])
    ports = {p["name"]: p["containerPort"] for p in c["ports"]}
    check(ports.get("http") == port, "the container port is the port deltamapd listens on (%d)" % port)
    for probe, path in (("readinessProbe", "/readyz"), ("livenessProbe", "/livez"), ("startupProbe", "/livez")):
        g = c[probe]["httpGet"]
        check(g["path"] == path and "GET" in SAMPLES.get(g["path"], ()) and ports.get(g["port"]) == port,
              "%s is GET %s on port %d, a route of the server" % (probe, path, port))
    grace = float(env.get("DELTAMAP_SHUTDOWN_GRACE", {}).get("value", DEFAULTS["DELTAMAP_SHUTDOWN_GRACE"]))
    check(pod["terminationGracePeriodSeconds"] > grace, "termination grace %ss is above --shutdown-grace %ss"
          % (pod["terminationGracePeriodSeconds"], grace))
    mounts = {m["name"]: m["mountPath"] for m in c["volumeMounts"]}
    claims = [t["metadata"]["name"] for t in sts["spec"]["volumeClaimTemplates"]]
    check("data" in claims and mounts.get("data") == env["DELTAMAP_DATA_DIR"]["value"],
          "each pod has its own volume at its data directory")
    check("PersistentVolumeClaim" not in by_kind
          and all("ReadWriteMany" not in t["spec"]["accessModes"] for t in sts["spec"]["volumeClaimTemplates"]),
          "no volume needs ReadWriteMany")
    return sts, svc


def haproxy_vars():
    text = read(os.path.join(D, "haproxy", "haproxy.cfg")) + read(os.path.join(D, "haproxy", "groups.cfg"))
    return set(re.findall(r"\$\{([A-Z0-9_]+)\}", text)), text


def test_proxy(sts, svc):
    kust = load_all(os.path.join(D, "kustomization.yaml"))[0]
    for r in kust["resources"]:
        check(os.path.exists(os.path.join(D, r)), "kustomization resource %s exists" % r)
    gen = kust["configMapGenerator"][0]
    files = {os.path.basename(f) for f in gen["files"]}
    for f in gen["files"]:
        check(os.path.exists(os.path.join(D, f)), "ConfigMap file %s exists" % f)
    docs = load_all(os.path.join(D, "kubernetes", "proxy.yaml"))
    dep = [d for d in docs if d["kind"] == "Deployment"][0]
    pod = dep["spec"]["template"]["spec"]
    check(any(v.get("configMap", {}).get("name") == gen["name"] for v in pod["volumes"]),
          "the proxy mounts the generated ConfigMap %s" % gen["name"])
    for c in pod["initContainers"] + pod["containers"]:
        cmd = " ".join(c.get("command", []) + c.get("args", []))
        for ref in re.findall(r"/etc/deltamap-proxy/([\w.]+)", cmd):
            check(ref in files, "%s uses %s from the ConfigMap" % (c["name"], ref))
    hap = [c for c in pod["containers"] if c["name"] == "haproxy"][0]
    env = {e["name"]: e.get("value", "") for e in hap["env"]}
    used, _ = haproxy_vars()
    check(used == set(env) - {"POD_NAMESPACE"},
          "HAProxy's environment sets exactly the variables its files use: %s" % sorted(used))
    name, replicas = sts["metadata"]["name"], sts["spec"]["replicas"]
    for i in range(replicas):
        want = "%s-%d.%s.$(POD_NAMESPACE).svc.cluster.local:8080" % (name, i, svc["metadata"]["name"])
        check(want in env.values(), "HAProxy reaches pod %d by its fully qualified name %s" % (i, want))
    comp = load_all(os.path.join(D, "compose.yaml"))[0]["services"]
    check(set(comp["haproxy"]["environment"]) == used, "compose sets HAProxy's variables too")
    members = [s for s in comp if s.startswith("g1-")]
    envs = [comp[m]["environment"] for m in members]
    check(len(members) == 3 and all(e["DELTAMAP_GROUP"] == "g1" and e["DELTAMAP_NODE_ID"] == m
                                    for m, e in zip(members, envs)),
          "compose: three members of group g1 with the same settings but their names")
    for m, e in zip(members, envs):
        for v in e:
            check(v in ENV_VARS, "compose %s: %s is a deltamapd setting" % (m, v))


def test_routes():
    _, text = haproxy_vars()
    samples = list(SAMPLES)
    for p in re.findall(r"path_beg (\S+)", text):
        check(any(s.startswith(p) for s in samples), "HAProxy path_beg %s is a route prefix" % p)
    for line in re.findall(r"path_end ([^\n]+)", text):
        for p in line.split():
            check(any(s.endswith(p) for s in samples), "HAProxy path_end %s ends a route" % p)
    for p in re.findall(r"path_reg (\S+)", text):
        check(any(re.match(p, s) for s in samples), "HAProxy path_reg %s matches a route" % p)
    for p in re.findall(r"httpchk GET (\S+)", text):
        check("GET" in SAMPLES.get(p, ()), "HAProxy health check GET %s is a route" % p)
    nodes = re.findall(r"^backend node_(\S+)\n(?:.*\n)*?\s+server (\S+)", text, re.M)
    check(len(nodes) >= 2 and all(a == b for a, b in nodes), "each node_X backend's server is node X: %s" % nodes)
    nginx = read(os.path.join(D, "nginx", "deltamap-ring.conf"))
    for rx in re.findall(r'"~(\^[^"]+)"', nginx):
        py = rx.replace("(?<m>", "(?P<m>")
        hits = [s for s in samples if re.match(py, s)]
        check(hits and all(re.match(py, s).group("m") == "m" for s in hits),
              "nginx key %s matches %d routes and captures their map" % (rx, len(hits)))


def main():
    test_everything_parses()
    sts, svc = test_group()
    test_proxy(sts, svc)
    test_routes()
    print("%d checks, %d failed" % (CHECKS, len(FAILS)))
    return 1 if FAILS else 0


if __name__ == "__main__":
    sys.exit(main())
