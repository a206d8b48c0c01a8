# HAProxy in front of every group, with the placement watcher beside it
# (docs/scaling.md, stage 2). The ConfigMap deltamap-proxy holds
# deploy/haproxy/{haproxy.cfg, groups.cfg, placement_watcher.py} unchanged
# (kustomization.yaml generates it from those files). etcd is the one the
# cluster already runs: set ETCD_URL. HAProxy and the watcher share the
# runtime API socket and the placement map through an emptyDir.
apiVersion: v1
kind: Service
metadata:
  name: deltamap
  labels: {app: deltamap-proxy}
spec:
  selector: {app: deltamap-proxy}
  ports:
    - {name: http, port: 8080, targetPort: http}
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: deltamap-proxy
  labels: {app: deltamap-proxy}
spec:
  replicas: 2
  selector:
    matchLabels: {app: deltamap-proxy}
  template:
    metadata:
      labels: {app: deltamap-proxy}
    spec:
      affinity:
        podAntiAffinity:
          preferredDuringSchedulingIgnoredDuringExecution:
            - weight: 100
              podAffinityTerm:
                labelSelector:
                  matchLabels: {app: deltamap-proxy}
                topologyKey: kubernetes.io/hostname
      # Pod Security "restricted" (the haproxy image runs as its user 99).
      securityContext:
        runAsNonRoot: true
        runAsUser: 99
        runAsGroup: 99
        fsGroup: 99
        seccompProfile: {type: RuntimeDefault}
      initContainers:
        - name: placement-file
          image: python:3.11-slim
          securityContext: {allowPrivilegeEscalation: false, capabilities: {drop: [ALL]}}
          # The placement as etcd holds it, before HAProxy loads the map file.
          command: ["python3", "/etc/deltamap-proxy/placement_watcher.py", "--file-only",
                    "--etcd", "$(ETCD_URL)", "--socket", "/run/deltamap/haproxy.sock", "--map-file", "/run/deltamap/placement.map"]
          env:
            - {name: ETCD_URL, value: "http://etcd:2379"}
          volumeMounts:
            - {name: config, mountPath: /etc/deltamap-proxy}
            - {name: run, mountPath: /run/deltamap}
      containers:
        - name: haproxy
          image: haproxy:2.6
          securityContext: {allowPrivilegeEscalation: false, capabilities: {drop: [ALL]}}
          args: ["-db", "-f", "/etc/deltamap-proxy/haproxy.cfg", "-f", "/etc/deltamap-proxy/groups.cfg"]
          env:
            - {name: DELTAMAP_PROXY_BIND, value: "0.0.0.0:8080"}
            - {name: DELTAMAP_HAPROXY_SOCKET, value: /run/deltamap/haproxy.sock}
            - {name: DELTAMAP_PLACEMENT, value: /run/deltamap/placement.map}
            - name: POD_NAMESPACE
              valueFrom: {fieldRef: {fieldPath: metadata.namespace}}
            # Fully qualified: HAProxy's resolvers use no search domains.
            - {name: DELTAMAP_G1_0, value: "deltamap-g1-0.deltamap-g1.$(POD_NAMESPACE).svc.cluster.local:8080"}
            - {name: DELTAMAP_G1_1, value: "deltamap-g1-1.deltamap-g1.$(POD_NAMESPACE).svc.cluster.local:8080"}
            - {name: DELTAMAP_G1_2, value: "deltamap-g1-2.deltamap-g1.$(POD_NAMESPACE).svc.cluster.local:8080"}
          ports:
            - {name: http, containerPort: 8080}
          readinessProbe:
            tcpSocket: {port: http}
            periodSeconds: 2
          volumeMounts:
            - {name: config, mountPath: /etc/deltamap-proxy}
            - {name: run, mountPath: /run/deltamap}
        - name: placement-watcher
          image: python:3.11-slim
          securityContext: {allowPrivilegeEscalation: false, capabilities: {drop: [ALL]}}
          command: ["python3", "/etc/deltamap-proxy/placement_watcher.py", "--etcd", "$(ETCD_URL)",
                    "--socket", "/run/deltamap/haproxy.sock", "--map-file", "/run/deltamap/placement.map"]
          env:
            - {name: ETCD_URL, value: "http://etcd:2379"}
          volumeMounts:
            - {name: config, mountPath: /etc/deltamap-proxy}
            - {name: run, mountPath: /run/deltamap}
      volumes:
        - name: config
          configMap: {name: deltamap-proxy}
        - name: run
          emptyDir: {}
