# One writer, one follower, HAProxy, etcd and the placement watcher on a
# laptop (docs/scaling.md, "On a laptop"), with the same files as production:
#   docker compose -f deploy/compose.yaml up --build
#   docker compose -f deploy/compose.yaml exec etcd etcdctl put /deltamap/placement/demo g1
#   curl -X PUT localhost:8080/v1/maps/demo -d '{"dim": 256}'     # through HAProxy, to the writer
# The proxy listens on localhost:8080; the writer backs up into the shared
# volume every 5 s after a change and the follower serves each backup.
name: deltamap
services:
  writer:
    build: {context: .., dockerfile: deploy/Dockerfile}
    image: deltamapd:latest
    hostname: g1-0
    environment:
      DELTAMAP_NODE_ID: g1-0
      DELTAMAP_BACKUP_DIR: /backups
      DELTAMAP_BACKUP_EVERY: "5"
    volumes: [writer-data:/var/lib/deltamap, backups:/backups]
  follower:
    image: deltamapd:latest
    depends_on: [writer]
    hostname: g1-1
    environment:
      DELTAMAP_NODE_ID: g1-1
      DELTAMAP_FOLLOW: /backups
      DELTAMAP_FOLLOW_INTERVAL: "5"
    volumes: [follower-data:/var/lib/deltamap, backups:/backups:ro]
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
      writer: {condition: service_started}
      follower: {condition: service_started}
      placement: {condition: service_completed_successfully}
    command: ["haproxy", "-db", "-f", "/etc/deltamap-proxy/haproxy.cfg", "-f", "/etc/deltamap-proxy/groups.cfg"]
    environment:
      DELTAMAP_PROXY_BIND: 0.0.0.0:8080
      DELTAMAP_HAPROXY_SOCKET: /run/deltamap/haproxy.sock
      DELTAMAP_PLACEMENT: /run/deltamap/placement.map
      DELTAMAP_G1_0: writer:8080
      DELTAMAP_G1_1: follower:8080
    ports: ["127.0.0.1:8080:8080"]
    volumes: [./haproxy:/etc/deltamap-proxy:ro, run:/run/deltamap]
  watcher:
    image: python:3.11-slim
    depends_on: [etcd, haproxy]
    command: ["python3", "/etc/deltamap-proxy/placement_watcher.py", "--etcd", "http://etcd:2379",
              "--socket", "/run/deltamap/haproxy.sock", "--map-file", "/run/deltamap/placement.map"]
    volumes: [./haproxy:/etc/deltamap-proxy:ro, run:/run/deltamap]
volumes:
  writer-data: {}
  follower-data: {}
  backups: {}
  run: {}
