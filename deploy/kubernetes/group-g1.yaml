# One replica group (docs/scaling.md, stage 2): a StatefulSet whose pod 0 is
# the writer (uploads, builds, a backup every 5 s after a change) and whose
# other pods are followers serving those backups, read-only; a headless
# Service giving each pod a stable DNS name (deltamap-g1-0.deltamap-g1),
# which is how HAProxy and session ids name nodes; a PodDisruptionBudget
# and anti-affinity so a drain or a lost host never takes the whole group.
#
# The backups live on a volume every pod of the group mounts (ReadWriteMany:
# an NFS or CSI share, or an object-store bucket mounted with rclone or
# s3fs; see docs/scaling.md). Copy this file per group (g2, g3, ...).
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
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: deltamap-g1-backups
  labels: {app: deltamap, group: g1}
spec:
  accessModes: [ReadWriteMany]
  resources: {requests: {storage: 200Gi}}
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: deltamap-g1
  labels: {app: deltamap, group: g1}
spec:
  serviceName: deltamap-g1
  replicas: 2
  podManagementPolicy: Parallel
  selector:
    matchLabels: {app: deltamap, group: g1}
  template:
    metadata:
      labels: {app: deltamap, group: g1}
    spec:
      # Above --shutdown-grace (25 s): requests in flight finish, then the
      # store closes cleanly before the kubelet's SIGKILL.
      terminationGracePeriodSeconds: 40
      affinity:
        podAntiAffinity:
          requiredDuringSchedulingIgnoredDuringExecution:
            - labelSelector:
                matchLabels: {app: deltamap, group: g1}
              topologyKey: kubernetes.io/hostname
      securityContext: {runAsNonRoot: true, runAsUser: 999, fsGroup: 999}
      containers:
        - name: deltamapd
          image: deltamapd:latest  # docker build -f deploy/Dockerfile -t deltamapd .
          command: ["/bin/sh", "-c"]
          # Pod 0 writes; the others follow its backups.
          args:
            - |
              if [ "${DELTAMAP_NODE_ID##*-}" = 0 ]; then
                export DELTAMAP_BACKUP_DIR=/backups DELTAMAP_BACKUP_EVERY=5
              else
                export DELTAMAP_FOLLOW=/backups DELTAMAP_FOLLOW_INTERVAL=5
              fi
              exec /usr/local/bin/deltamapd
          env:
            - name: DELTAMAP_NODE_ID
              valueFrom: {fieldRef: {fieldPath: metadata.name}}
            - {name: DELTAMAP_LISTEN, value: "0.0.0.0:8080"}
            - {name: DELTAMAP_DATA_DIR, value: /var/lib/deltamap}
            - {name: DELTAMAP_SHUTDOWN_GRACE, value: "25"}
            - {name: DELTAMAP_WORKERS, value: "2"}
            - {name: DELTAMAP_ADMIN_KEY_FILE, value: /etc/deltamap/admin-key}
            - {name: DELTAMAP_VEHICLE_KEY_FILE, value: /etc/deltamap/vehicle-key}
          ports:
            - {name: http, containerPort: 8080}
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
            - {name: backups, mountPath: /backups}
            - {name: keys, mountPath: /etc/deltamap, readOnly: true}
      volumes:
        - name: backups
          persistentVolumeClaim: {claimName: deltamap-g1-backups}
        - name: keys
          secret: {secretName: deltamap-keys}
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: [ReadWriteOnce]
        resources: {requests: {storage: 100Gi}}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: deltamap-g1
spec:
  maxUnavailable: 1
  selector:
    matchLabels: {app: deltamap, group: g1}
