# Prometheus scrape config for deltamapd (metrics on the API port, no key needed).
scrape_configs:
  - job_name: deltamapd
    scrape_interval: 15s
    metrics_path: /metrics
    static_configs:
      - targets: ["127.0.0.1:8080"]
