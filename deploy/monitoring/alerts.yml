# Prometheus alert rules for deltamapd. Load with `rule_files:` (see
# prometheus.yml beside this file); unit tests: alerts_test.yml, run by
# `promtool test rules alerts_test.yml` (and by the test suite).
# The scrape job is assumed to be called "deltamapd".
groups:
  - name: deltamapd
    rules:
      - alert: DeltamapInstanceDown
        expr: up{job="deltamapd"} == 0
        for: 1m
        labels: {severity: critical}
        annotations:
          summary: "deltamapd {{ $labels.instance }} does not answer /metrics"
          description: "The scrape has failed for a minute: the process is down or unreachable; its maps are not served."

      - alert: DeltamapHighErrorRatio
        expr: |
          sum by (instance) (rate(deltamap_http_requests_total{code=~"5.."}[5m]))
            / sum by (instance) (rate(deltamap_http_requests_total[5m])) > 0.01
        for: 5m
        labels: {severity: warning}
        annotations:
          summary: "deltamapd {{ $labels.instance }}: {{ $value | humanizePercentage }} of requests fail with 5xx"
          description: "More than 1% of requests have answered 5xx for 5 minutes (503: shutting down or over the connection cap; 507: disk full; 500: a bug, see the log by request_id)."

      - alert: DeltamapSessionLatencyHigh
        # Only on at least one batch per second over the 5 minutes (300
        # batches): the p99 of a few dozen batches is their slowest one, and
        # a lone short stream on a busy or instrumented build must not page.
        expr: |
          histogram_quantile(0.99, sum by (instance, le)
            (rate(deltamap_http_request_duration_seconds_bucket{route="/v1/sessions/{id}/frames"}[5m]))) > 0.1
            and sum by (instance)
            (rate(deltamap_http_request_duration_seconds_count{route="/v1/sessions/{id}/frames"}[5m])) >= 1
        for: 10m
        labels: {severity: warning}
        annotations:
          summary: "deltamapd {{ $labels.instance }}: session batches p99 {{ $value | humanizeDuration }}"
          description: "The 99th percentile of session batch latency has been above 100 ms for 10 minutes (the node is saturated: docs/performance.md gives about 5,000 frames/s per 2-core node)."

      - alert: DeltamapMapFailed
        expr: deltamap_maps{state="failed"} > 0
        for: 1m
        labels: {severity: critical}
        annotations:
          summary: "deltamapd {{ $labels.instance }}: {{ $value }} map(s) failed"
          description: "A map failed to load or build and is not served; GET /v1/maps lists the message (docs/reliability.md)."

      - alert: DeltamapBuildStuck
        # No change within any 5-minute window for 30 minutes (a fresh series
        # has no history, so `changes(...[30m]) == 0` alone would fire early).
        expr: deltamap_map_build_progress < 1 and changes(deltamap_map_build_progress[5m]) == 0
        for: 30m
        labels: {severity: warning}
        annotations:
          summary: "deltamapd {{ $labels.instance }}: the build of map {{ $labels.map }} has not moved for 30 minutes"
          description: "Its progress has stayed at {{ $value }}; a 1M-frame build takes about 83 s in all."

      - alert: DeltamapStorageWritesStopped
        expr: deltamap_storage_errors > 0
        for: 1m
        labels: {severity: critical}
        annotations:
          summary: "deltamapd {{ $labels.instance }}: writes stopped on {{ $value }} database(s)"
          description: "A storage error (usually a full disk) stopped writes: uploads and builds answer 507, matching goes on. Free space, then the server resumes (docs/reliability.md)."

      - alert: DeltamapWritesRefused
        expr: deltamap_writes_admitted == 0
        for: 1m
        labels: {severity: critical}
        annotations:
          summary: "deltamapd {{ $labels.instance }}: writes refused, the data directory is below its reserve"
          description: "Uploads, commits and map creations answer 507 naming what to free; reads, sessions and deletions go on. Delete maps or free the disk; writes resume by themselves (docs/reliability.md, A full disk)."

      - alert: DeltamapDiskAlmostFull
        expr: |
          deltamap_data_dir_bytes{kind="free"} / ignoring(kind) deltamap_data_dir_bytes{kind="total"} < 0.05
        for: 5m
        labels: {severity: warning}
        annotations:
          summary: "deltamapd {{ $labels.instance }}: {{ $value | humanizePercentage }} of the data directory's disk is free"
          description: "Below 5% free: the next upload or build may fail with 507."

      - alert: DeltamapDiskFullSoon
        # Only on 30+ minutes of history: a fit to a few seconds of a busy
        # disk extrapolates to "full" at once (the scrape test saw it).
        expr: |
          predict_linear(deltamap_data_dir_bytes{kind="free"}[1h], 4 * 3600) < 0
            and deltamap_data_dir_bytes{kind="free"} offset 30m
        for: 10m
        labels: {severity: warning}
        annotations:
          summary: "deltamapd {{ $labels.instance }}: the data directory's disk fills within 4 hours at the last hour's rate"

      - alert: DeltamapBackupsFailing
        expr: deltamap_backup{kind="failing_seconds"} > 600
        for: 1m
        labels: {severity: critical}
        annotations:
          summary: "deltamapd {{ $labels.instance }}: backups have failed for {{ $value | humanizeDuration }}"
          description: "The writer's backups fail (a full, read-only or unmounted backup directory; the log and /readyz say why): followers fall behind and a failover would lose every commit since the last backup."

      - alert: DeltamapFollowerRefusedBackup
        expr: changes(deltamap_follower_refused_manifests[15m]) > 0
        labels: {severity: warning}
        annotations:
          summary: "deltamapd {{ $labels.instance }} refused a backup manifest in the last 15 minutes"
          description: "A manifest went back in id or term, or lost maps without a recorded delete; the follower keeps serving its copy. GET /v1/admin/backups on it says why (docs/scaling.md, Replica groups on etcd)."

      - alert: DeltamapGroupHasNoWriter
        expr: max by (group) (deltamap_group_role{role="writer"}) == 0
        for: 1m
        labels: {severity: critical}
        annotations:
          summary: "replica group {{ $labels.group }} has had no writer for a minute"
          description: "No member holds the writer's lease: uploads and commits answer 409 'no writer is elected'. Check etcd, and that a member serves the newest backup (only it may campaign)."
