# One replica group (docs/scaling.md, "Replica groups on etcd"): a
# StatefulSet whose pods all run the same arguments and elect their writer
# through etcd (the role comes from the lease, never from the ordinal; a
# killed writer is replaced by a follower within about the lease TTL, 5 s);
# a headless Service giving each pod a stable DNS name, which is how
# HAProxy, the other members and session ids name nodes; a
# PodDisruptionBudget and anti-affinity so a drain or a lost host never
# takes the whole group.
#
# No shared volume: each pod keeps its backups on its own volume
# (--backup-transfer http) and followers copy the writer's over HTTP with
# the admin key, so any ReadWriteOnce storage class works. Copy this file
# per group (g2, g3, ...).
#
# Memory (the sizing rule of docs/scaling.md): the maps held (about 0.82 GB
# per 1M frames at 128 dimensions), twice while a follower swaps in a newer
# backup (the old copy serves until the new one is open), plus
# --session-memory, --work-memory and 1 GiB for the rest. Here: up to 8M
# frames (6.6 GB, 13.2 GB during a swap) + 4 GiB sessions + 1 GiB batch
# work + 1 GiB = about 19.5 GiB; the limit leaves room above that on 24 GB
# nodes.
apiVersion: v1
kind: Service
metadata:
  name: deltamap-g1
  labels: {app: deltamap, group: g1}
spec:
  clusterIP: None
  publishNotReadyAddresses: true  # session calls reach a draining node
  selector: {app: deltamap, group: g1}
  ports:
    - {name: http, port: 8080, targetPort: http}
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: deltamap-g1
  labels: {app: deltamap, group: g1}
spec:
  serviceName: deltamap-g1
  replicas: 3
  podManagementPolicy: Parallel
  selector:
    matchLabels: {app: deltamap, group: g1}
  template:
    metadata:
      labels: {app: deltamap, group: g1}
    spec:
      # Above the preStop drain (5 s) + --shutdown-grace (25 s): requests in
      # flight finish, a writer hands its role over, then the store closes
      # cleanly before the kubelet's SIGKILL.
      terminationGracePeriodSeconds: 40
      affinity:
        podAntiAffinity:
          requiredDuringSchedulingIgnoredDuringExecution:
            - labelSelector:
                matchLabels: {app: deltamap, group: g1}
              topologyKey: kubernetes.io/hostname
      # Pod Security "restricted": non-root, no privilege escalation, no
      # capabilities, the runtime's seccomp profile.
      securityContext:
        runAsNonRoot: true
        runAsUser: 999
        runAsGroup: 999
        fsGroup: 999
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: deltamapd
          image: deltamapd:latest  # docker build -f deploy/Dockerfile -t deltamapd .
          command: ["/usr/local/bin/deltamapd"]
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          env:
            - name: POD_NAME
              valueFrom: {fieldRef: {fieldPath: metadata.name}}
            - name: POD_NAMESPACE
              valueFrom: {fieldRef: {fieldPath: metadata.namespace}}
            - {name: DELTAMAP_NODE_ID, value: "$(POD_NAME)"}
            - {name: DELTAMAP_GROUP, value: g1}
            - {name: DELTAMAP_ETCD, value: "http://etcd:2379"}
            - {name: DELTAMAP_LEASE_TTL, value: "5"}
            - {name: DELTAMAP_BACKUP_DIR, value: /var/lib/deltamap/backups}
            - {name: DELTAMAP_BACKUP_TRANSFER, value: http}
            - {name: DELTAMAP_BACKUP_EVERY, value: "1"}
            # Fully qualified: the other members' and HAProxy's resolvers use no search domains.
            - {name: DELTAMAP_ADVERTISE, value: "$(POD_NAME).deltamap-g1.$(POD_NAMESPACE).svc.cluster.local:8080"}
            - {name: DELTAMAP_LISTEN, value: "0.0.0.0:8080"}
            - {name: DELTAMAP_DATA_DIR, value: /var/lib/deltamap}
            - {name: DELTAMAP_SHUTDOWN_GRACE, value: "25"}
            - {name: DELTAMAP_WORKERS, value: "2"}
            - {name: DELTAMAP_SESSION_MEMORY, value: "4294967296"}
            - {name: DELTAMAP_WORK_MEMORY, value: "1073741824"}
            - {name: DELTAMAP_ADMIN_KEY_FILE, value: /etc/deltamap/admin-key}
            - {name: DELTAMAP_VEHICLE_KEY_FILE, value: /etc/deltamap/vehicle-key}
          ports:
            - {name: http, containerPort: 8080}
          # Drain before SIGTERM: /readyz 503 at once, so HAProxy (checks
          # every 250 ms) opens no new session here while the open ones go on.
          lifecycle:
            preStop:
              exec:
                command: ["/bin/sh", "-c", "curl -fsS -X PUT -H \"Authorization: Bearer $(cat /etc/deltamap/admin-key)\" http://127.0.0.1:8080/v1/admin/drain >/dev/null; sleep 5"]
          # Ready: the maps are loaded (a follower: its first backup served)
          # and the node is not draining or shutting down.
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 2
            failureThreshold: 1
          livenessProbe:
            httpGet: {path: /livez, port: http}
            periodSeconds: 10
            failureThreshold: 3
          # A 1M-frame map opens in about 6 s, a follower restores one in
          # under 15 s; allow 10 minutes for many maps before liveness counts.
          startupProbe:
            httpGet: {path: /livez, port: http}
            periodSeconds: 5
            failureThreshold: 120
          resources:
            requests: {cpu: "2", memory: 20Gi}
            limits: {memory: 22Gi}
          volumeMounts:
            - {name: data, mountPath: /var/lib/deltamap}
            - {name: keys, mountPath: /etc/deltamap, readOnly: true}
            - {name: tmp, mountPath: /tmp}
      volumes:
        - name: keys
          secret: {secretName: deltamap-keys}
        - name: tmp
          emptyDir: {}
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: [ReadWriteOnce]
        resources: {requests: {storage: 200Gi}}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: deltamap-g1
spec:
  maxUnavailable: 1
  selector:
    matchLabels: {app: deltamap, group: g1}
