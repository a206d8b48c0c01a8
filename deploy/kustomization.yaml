# kubectl apply -k deploy/   (after: kubectl create secret generic deltamap-keys
#   --from-file=admin-key=ADMIN_KEY_FILE --from-file=vehicle-key=VEHICLE_KEY_FILE)
# One replica group (kubernetes/group-g1.yaml; copy it per group and add
# its backends to haproxy/groups.cfg) and the proxy with its placement
# watcher, whose ConfigMap is made from the files HAProxy and the tests use.
resources:
  - kubernetes/group-g1.yaml
  - kubernetes/proxy.yaml
configMapGenerator:
  - name: deltamap-proxy
    files:
      - haproxy/haproxy.cfg
      - haproxy/groups.cfg
      - haproxy/placement_watcher.py
