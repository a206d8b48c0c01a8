# A replica group of three members, HAProxy, etcd and the placement watcher
# on a laptop (docs/scaling.md, "On a laptop"), with the same files as
# production:
#   docker compose -f deploy/compose.yaml up --build
#   docker compose -f deploy/compose.yaml exec etcd etcdctl put /deltamap/placement/demo g1
#   curl -X PUT localhost:8080/v1/maps/demo -d '{"dim": 256}'     # through HAProxy, to the elected writer
# The members run the same arguments and elect their writer through etcd;
# each keeps its backups on its own volume and followers copy the writer's
# over HTTP. `docker compose kill g1-0` (or whichever is the writer: GET
# /v1/admin/group) and another takes over within about 5 s.
name: deltamap
x-member: &member
  image: deltamapd:latest
  depends_on: [etcd]
  environment: &member-env
    DELTAMAP_GROUP: g1
    DELTAMAP_ETCD: http://etcd:2379
    DELTAMAP_BACKUP_DIR: /var/lib/deltamap/backups
    DELTAMAP_BACKUP_TRANSFER: http
    DELTAMAP_BACKUP_EVERY: "1"
services:
  g1-0:
    <<: *member
    build: {context: .., dockerfile: deploy/Dockerfile}
    hostname: g1-0
    environment: {<<: *member-env, DELTAMAP_NODE_ID: g1-0, DELTAMAP_ADVERTISE: "g1-0:8080"}
    volumes: [g1-0-data:/var/lib/deltamap]
  g1-1:
    <<: *member
    hostname: g1-1
    environment: {<<: *member-env, DELTAMAP_NODE_ID: g1-1, DELTAMAP_ADVERTISE: "g1-1:8080"}
    volumes: [g1-1-data:/var/lib/deltamap]
  g1-2:
    <<: *member
    hostname: g1-2
    environment: {<<: *member-env, DELTAMAP_NODE_ID: g1-2, DELTAMAP_ADVERTISE: "g1-2:8080"}
    volumes: [g1-2-data:/var/lib/deltamap]
  etcd:
    image: quay.io/coreos/etcd:v3.4.23
    command: ["etcd", "--listen-client-urls", "http://0.0.0.0:2379", "--advertise-client-urls", "http://etcd:2379"]
  placement:  # the map file HAProxy starts with, as etcd holds the placement
    image: python:3.11-slim
    depends_on: [etcd]
    restart: on-failure
    command: ["python3", "/etc/deltamap-proxy/placement_watcher.py", "--file-only", "--etcd", "http://etcd:2379",
              "--socket", "/run/deltamap/haproxy.sock", "--map-file", "/run/deltamap/placement.map"]
    volumes: [./haproxy:/etc/deltamap-proxy:ro, run:/run/deltamap]
  haproxy:
    image: haproxy:2.6
    user: root  # creates its runtime socket in the shared volume
    depends_on:
      g1-0: {condition: service_started}
      g1-1: {condition: service_started}
      g1-2: {condition: service_started}
      placement: {condition: service_completed_successfully}
    command: ["haproxy", "-db", "-f", "/etc/deltamap-proxy/haproxy.cfg", "-f", "/etc/deltamap-proxy/groups.cfg"]
    environment:
      DELTAMAP_PROXY_BIND: 0.0.0.0:8080
      DELTAMAP_HAPROXY_SOCKET: /run/deltamap/haproxy.sock
      DELTAMAP_PLACEMENT: /run/deltamap/placement.map
      DELTAMAP_G1_0: g1-0:8080
      DELTAMAP_G1_1: g1-1:8080
      DELTAMAP_G1_2: g1-2:8080
    ports: ["127.0.0.1:8080:8080"]
    volumes: [./haproxy:/etc/deltamap-proxy:ro, run:/run/deltamap]
  watcher:  # the placement, and writer_g1 pointed at the elected writer
    image: python:3.11-slim
    depends_on: [etcd, haproxy]
    command: ["python3", "/etc/deltamap-proxy/placement_watcher.py", "--etcd", "http://etcd:2379",
              "--socket", "/run/deltamap/haproxy.sock", "--map-file", "/run/deltamap/placement.map"]
    volumes: [./haproxy:/etc/deltamap-proxy:ro, run:/run/deltamap]
volumes:
  g1-0-data: {}
  g1-1-data: {}
  g1-2-data: {}
  run: {}
