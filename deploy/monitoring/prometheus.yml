# Prometheus configuration for deltamapd: the scrape (metrics on the API
# port; add `authorization: {credentials_file: ...}` when the server runs
# with --metrics-key) and the alert rules beside this file.
global:
  scrape_interval: 15s
  evaluation_interval: 15s
rule_files:
  - alerts.yml
scrape_configs:
  - job_name: deltamapd
    metrics_path: /metrics
    static_configs:
      - targets: ["127.0.0.1:8080"]
