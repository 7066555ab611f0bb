# Prometheus for docker/compose.yml. Every planner replica is a target: the compose DNS name "planner" returns
# one A record per replica, re-read every 10 s, so scaling up or down changes the targets without a reload.
global:
  scrape_interval: 5s
  evaluation_interval: 5s

scrape_configs:
  - job_name: trajplan
    metrics_path: /metrics
    dns_sd_configs:
      - names: [planner]
        type: A
        port: 8000
        refresh_interval: 10s

  - job_name: envoy
    metrics_path: /stats/prometheus
    static_configs:
      - targets: ["lb:9901"]

  - job_name: prometheus
    static_configs:
      - targets: ["localhost:9090"]
