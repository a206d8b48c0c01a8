# promtool test rules alerts_test.yml: each alert fires on the series that
# should fire it, with its labels and annotations, and stays quiet on a
# healthy instance beside it.
rule_files: [alerts.yml]
evaluation_interval: 1m
tests:
  - name: instance down
    interval: 1m
    input_series:
      - series: 'up{job="deltamapd", instance="a:8080"}'
        values: '0x5'
      - series: 'up{job="deltamapd", instance="b:8080"}'
        values: '1x5'
    alert_rule_test:
      - eval_time: 30s
        alertname: DeltamapInstanceDown
        exp_alerts: []
      - eval_time: 3m
        alertname: DeltamapInstanceDown
        exp_alerts:
          - exp_labels: {severity: critical, job: deltamapd, instance: "a:8080"}
            exp_annotations:
              summary: "deltamapd a:8080 does not answer /metrics"
              description: "The scrape has failed for a minute: the process is down or unreachable; its maps are not served."

  - name: error ratio
    interval: 1m
    input_series:
      - series: 'deltamap_http_requests_total{job="deltamapd", instance="a:8080", method="POST", route="/v1/sessions/{id}/frames", code="503"}'
        values: '0+2x20'
      - series: 'deltamap_http_requests_total{job="deltamapd", instance="a:8080", method="POST", route="/v1/sessions/{id}/frames", code="200"}'
        values: '0+98x20'
      - series: 'deltamap_http_requests_total{job="deltamapd", instance="b:8080", method="POST", route="/v1/sessions/{id}/frames", code="503"}'
        values: '0x20'
      - series: 'deltamap_http_requests_total{job="deltamapd", instance="b:8080", method="POST", route="/v1/sessions/{id}/frames", code="404"}'
        values: '0+50x20'
      - series: 'deltamap_http_requests_total{job="deltamapd", instance="b:8080", method="POST", route="/v1/sessions/{id}/frames", code="200"}'
        values: '0+50x20'
    alert_rule_test:
      - eval_time: 4m
        alertname: DeltamapHighErrorRatio
        exp_alerts: []
      - eval_time: 10m
        alertname: DeltamapHighErrorRatio
        exp_alerts:
          - exp_labels: {severity: warning, instance: "a:8080"}
            exp_annotations:
              summary: "deltamapd a:8080: 2% of requests fail with 5xx"
              description: "More than 1% of requests have answered 5xx for 5 minutes (503: shutting down or over the connection cap; 507: disk full; 500: a bug, see the log by request_id)."

  - name: session latency
    interval: 1m
    input_series:
      - series: 'deltamap_http_request_duration_seconds_bucket{job="deltamapd", instance="a:8080", route="/v1/sessions/{id}/frames", le="0.05"}'
        values: '0+90x30'
      - series: 'deltamap_http_request_duration_seconds_bucket{job="deltamapd", instance="a:8080", route="/v1/sessions/{id}/frames", le="0.1"}'
        values: '0+92x30'
      - series: 'deltamap_http_request_duration_seconds_bucket{job="deltamapd", instance="a:8080", route="/v1/sessions/{id}/frames", le="0.25"}'
        values: '0+95x30'
      - series: 'deltamap_http_request_duration_seconds_bucket{job="deltamapd", instance="a:8080", route="/v1/sessions/{id}/frames", le="+Inf"}'
        values: '0+100x30'
      - series: 'deltamap_http_request_duration_seconds_bucket{job="deltamapd", instance="b:8080", route="/v1/sessions/{id}/frames", le="0.05"}'
        values: '0+100x30'
      - series: 'deltamap_http_request_duration_seconds_bucket{job="deltamapd", instance="b:8080", route="/v1/sessions/{id}/frames", le="+Inf"}'
        values: '0+100x30'
      - series: 'deltamap_http_request_duration_seconds_count{job="deltamapd", instance="a:8080", route="/v1/sessions/{id}/frames"}'
        values: '0+100x30'
      - series: 'deltamap_http_request_duration_seconds_count{job="deltamapd", instance="b:8080", route="/v1/sessions/{id}/frames"}'
        values: '0+100x30'
      # c: every batch slow, but 10 a minute (one short stream): too few
      # for a p99, so no alert.
      - series: 'deltamap_http_request_duration_seconds_bucket{job="deltamapd", instance="c:8080", route="/v1/sessions/{id}/frames", le="0.1"}'
        values: '0x30'
      - series: 'deltamap_http_request_duration_seconds_bucket{job="deltamapd", instance="c:8080", route="/v1/sessions/{id}/frames", le="0.5"}'
        values: '0+10x30'
      - series: 'deltamap_http_request_duration_seconds_bucket{job="deltamapd", instance="c:8080", route="/v1/sessions/{id}/frames", le="+Inf"}'
        values: '0+10x30'
      - series: 'deltamap_http_request_duration_seconds_count{job="deltamapd", instance="c:8080", route="/v1/sessions/{id}/frames"}'
        values: '0+10x30'
    alert_rule_test:
      - eval_time: 8m
        alertname: DeltamapSessionLatencyHigh
        exp_alerts: []
      - eval_time: 15m
        alertname: DeltamapSessionLatencyHigh
        exp_alerts:
          - exp_labels: {severity: warning, instance: "a:8080"}
            exp_annotations:
              summary: "deltamapd a:8080: session batches p99 250ms"
              description: "The 99th percentile of session batch latency has been above 100 ms for 10 minutes (the node is saturated: docs/performance.md gives about 5,000 frames/s per 2-core node)."

  - name: map failed, storage stopped, disk
    interval: 1m
    input_series:
      - series: 'deltamap_maps{job="deltamapd", instance="a:8080", state="failed"}'
        values: '0 1x10'
      - series: 'deltamap_maps{job="deltamapd", instance="b:8080", state="failed"}'
        values: '0x10'
      - series: 'deltamap_storage_errors{job="deltamapd", instance="a:8080"}'
        values: '0 0 2x10'
      - series: 'deltamap_storage_errors{job="deltamapd", instance="b:8080"}'
        values: '0x10'
      - series: 'deltamap_data_dir_bytes{job="deltamapd", instance="a:8080", kind="free"}'
        values: '3x10'
      - series: 'deltamap_data_dir_bytes{job="deltamapd", instance="a:8080", kind="total"}'
        values: '100x10'
      - series: 'deltamap_data_dir_bytes{job="deltamapd", instance="b:8080", kind="free"}'
        values: '60x10'
      - series: 'deltamap_data_dir_bytes{job="deltamapd", instance="b:8080", kind="total"}'
        values: '100x10'
      - series: 'deltamap_writes_admitted{job="deltamapd", instance="a:8080"}'
        values: '1 1 0x10'
      - series: 'deltamap_writes_admitted{job="deltamapd", instance="b:8080"}'
        values: '1x10'
    alert_rule_test:
      - eval_time: 2m
        alertname: DeltamapWritesRefused
        exp_alerts: []
      - eval_time: 4m
        alertname: DeltamapWritesRefused
        exp_alerts:
          - exp_labels: {severity: critical, job: deltamapd, instance: "a:8080"}
            exp_annotations:
              summary: "deltamapd a:8080: writes refused, the data directory is below its reserve"
              description: "Uploads, commits and map creations answer 507 naming what to free; reads, sessions and deletions go on. Delete maps or free the disk; writes resume by themselves (docs/reliability.md, A full disk)."
      - eval_time: 1m
        alertname: DeltamapMapFailed
        exp_alerts: []
      - eval_time: 3m
        alertname: DeltamapMapFailed
        exp_alerts:
          - exp_labels: {severity: critical, job: deltamapd, instance: "a:8080", state: failed}
            exp_annotations:
              summary: "deltamapd a:8080: 1 map(s) failed"
              description: "A map failed to load or build and is not served; GET /v1/maps lists the message (docs/reliability.md)."
      - eval_time: 5m
        alertname: DeltamapStorageWritesStopped
        exp_alerts:
          - exp_labels: {severity: critical, job: deltamapd, instance: "a:8080"}
            exp_annotations:
              summary: "deltamapd a:8080: writes stopped on 2 database(s)"
              description: "A storage error (usually a full disk) stopped writes: uploads and builds answer 507, matching goes on. Free space, then the server resumes (docs/reliability.md)."
      - eval_time: 3m
        alertname: DeltamapDiskAlmostFull
        exp_alerts: []
      - eval_time: 6m
        alertname: DeltamapDiskAlmostFull
        exp_alerts:
          - exp_labels: {severity: warning, job: deltamapd, instance: "a:8080"}
            exp_annotations:
              summary: "deltamapd a:8080: 3% of the data directory's disk is free"
              description: "Below 5% free: the next upload or build may fail with 507."

  - name: disk fills soon
    interval: 1m
    input_series:
      - series: 'deltamap_data_dir_bytes{job="deltamapd", instance="a:8080", kind="free"}'
        values: '100000-500x90'
      - series: 'deltamap_data_dir_bytes{job="deltamapd", instance="b:8080", kind="free"}'
        values: '100000x90'
      # falling fast, but only for the last 20 minutes: too little history
      - series: 'deltamap_data_dir_bytes{job="deltamapd", instance="c:8080", kind="free"}'
        values: '_x60 100000-3000x30'
    alert_rule_test:
      - eval_time: 80m
        alertname: DeltamapDiskFullSoon
        exp_alerts:
          - exp_labels: {severity: warning, job: deltamapd, instance: "a:8080", kind: free}
            exp_annotations:
              summary: "deltamapd a:8080: the data directory's disk fills within 4 hours at the last hour's rate"

  - name: build stuck
    interval: 1m
    input_series:
      # stuck at 0.4 from the start
      - series: 'deltamap_map_build_progress{job="deltamapd", instance="a:8080", map="big"}'
        values: '0.4x60'
      # moves every 4 minutes: slow, not stuck
      - series: 'deltamap_map_build_progress{job="deltamapd", instance="a:8080", map="slow"}'
        values: '0.1 0.1 0.1 0.1 0.2 0.2 0.2 0.2 0.3 0.3 0.3 0.3 0.4 0.4 0.4 0.4 0.5 0.5 0.5 0.5 0.6 0.6 0.6 0.6 0.7 0.7 0.7 0.7 0.8 0.8 0.8 0.8 0.85 0.85 0.85 0.85 0.9 0.9 0.9 0.9 0.95 0.95 0.95 0.95 0.97'
      # idle map: progress 1
      - series: 'deltamap_map_build_progress{job="deltamapd", instance="a:8080", map="idle"}'
        values: '1x60'
    alert_rule_test:
      - eval_time: 20m
        alertname: DeltamapBuildStuck
        exp_alerts: []
      - eval_time: 40m
        alertname: DeltamapBuildStuck
        exp_alerts:
          - exp_labels: {severity: warning, job: deltamapd, instance: "a:8080", map: big}
            exp_annotations:
              summary: "deltamapd a:8080: the build of map big has not moved for 30 minutes"
              description: "Its progress has stayed at 0.4; a 1M-frame build takes about 83 s in all."

  - name: replication
    interval: 1m
    input_series:
      # a writer whose backups fail from minute 5 on; another whose work
      - series: 'deltamap_backup{job="deltamapd", instance="a:8080", kind="failing_seconds"}'
        values: '0x4 60+60x20'
      - series: 'deltamap_backup{job="deltamapd", instance="b:8080", kind="failing_seconds"}'
        values: '0x25'
      # a follower that refused one manifest at minute 3
      - series: 'deltamap_follower_refused_manifests{job="deltamapd", instance="c:8080"}'
        values: '0x2 1x30'
      - series: 'deltamap_follower_refused_manifests{job="deltamapd", instance="d:8080"}'
        values: '0x32'
      # group g1 loses its writer at minute 3; g2 keeps one
      - series: 'deltamap_group_role{job="deltamapd", instance="a:8080", group="g1", role="writer"}'
        values: '1x2 0x10'
      - series: 'deltamap_group_role{job="deltamapd", instance="c:8080", group="g1", role="writer"}'
        values: '0x12'
      - series: 'deltamap_group_role{job="deltamapd", instance="e:8080", group="g2", role="writer"}'
        values: '1x12'
    alert_rule_test:
      - eval_time: 10m
        alertname: DeltamapBackupsFailing
        exp_alerts: []
      - eval_time: 16m
        alertname: DeltamapBackupsFailing
        exp_alerts:
          - exp_labels: {severity: critical, job: deltamapd, instance: "a:8080", kind: failing_seconds}
            exp_annotations:
              summary: "deltamapd a:8080: backups have failed for 12m 0s"
              description: "The writer's backups fail (a full, read-only or unmounted backup directory; the log and /readyz say why): followers fall behind and a failover would lose every commit since the last backup."
      - eval_time: 2m
        alertname: DeltamapFollowerRefusedBackup
        exp_alerts: []
      - eval_time: 5m
        alertname: DeltamapFollowerRefusedBackup
        exp_alerts:
          - exp_labels: {severity: warning, job: deltamapd, instance: "c:8080"}
            exp_annotations:
              summary: "deltamapd c:8080 refused a backup manifest in the last 15 minutes"
              description: "A manifest went back in id or term, or lost maps without a recorded delete; the follower keeps serving its copy. GET /v1/admin/backups on it says why (docs/scaling.md, Replica groups on etcd)."
      - eval_time: 25m
        alertname: DeltamapFollowerRefusedBackup
        exp_alerts: []
      - eval_time: 3m
        alertname: DeltamapGroupHasNoWriter
        exp_alerts: []
      - eval_time: 6m
        alertname: DeltamapGroupHasNoWriter
        exp_alerts:
          - exp_labels: {severity: critical, group: g1}
            exp_annotations:
              summary: "replica group g1 has had no writer for a minute"
              description: "No member holds the writer's lease: uploads and commits answer 409 'no writer is elected'. Check etcd, and that a member serves the newest backup (only it may campaign)."
