# A scrape job for an existing Prometheus: mount this ConfigMap (e.g. at /etc/prometheus/trajplan) and list
# its file in prometheus.yml under `scrape_config_files: [/etc/prometheus/trajplan/trajplan.yml]` (Prometheus
# >= 2.43). It scrapes /metrics on the `http` port of every trajplan pod (Prometheus' service account needs
# get, list and watch on pods in trajplan's namespace); the job name `trajplan` and the `instance` label are
# what the Grafana dashboard (docker/grafana/dashboards/trajplan.json) selects.
apiVersion: v1
kind: ConfigMap
metadata:
  name: trajplan-prometheus-scrape
  labels:
    app.kubernetes.io/name: trajplan
data:
  trajplan.yml: |
    scrape_configs:
      - job_name: trajplan
        metrics_path: /metrics
        scrape_interval: 5s
        kubernetes_sd_configs:
          - role: pod
        relabel_configs:
          - source_labels: [__meta_kubernetes_pod_label_app_kubernetes_io_name]
            regex: trajplan
            action: keep
          - source_labels: [__meta_kubernetes_pod_container_port_name]
            regex: http
            action: keep
          - source_labels: [__meta_kubernetes_pod_name]
            target_label: pod
