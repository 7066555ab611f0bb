# trajplan behind an L7 load balancer, with Prometheus and Grafana.
#
#   docker compose -f docker/compose.yml up -d --build --scale planner=3
#
# planner   the service image; no host ports, so any number of replicas can run (--scale planner=N)
# lb        envoy: REST on :8000, gRPC on :50051, balanced per request over every ready replica; it re-resolves
#           the compose DNS name "planner" every 5 s, so replicas added or removed are picked up
# prometheus  :9090, discovers every replica through the same DNS name (dns_sd_configs)
# grafana   :3000, datasource and the trajplan dashboard provisioned
name: trajplan

services:
  planner:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: trajplan:0.1.0
    environment:
      TRAJPLAN_WORKERS: ${TRAJPLAN_WORKERS:-2}
      TRAJPLAN_MAX_BATCH_SIZE: ${TRAJPLAN_MAX_BATCH_SIZE:-32}
      # a worker past this resident size is replaced between jobs: 2 x 512 MiB + the main process fits 2 GiB
      TRAJPLAN_WORKER_MAX_RSS_MB: ${TRAJPLAN_WORKER_MAX_RSS_MB:-512}
    expose:
      - "8000"
      - "50051"
    deploy:
      resources:
        limits:
          cpus: "2"
          memory: 2g
    stop_grace_period: 30s
    restart: unless-stopped

  lb:
    image: envoyproxy/envoy:v1.32.1
    command: ["envoy", "-c", "/etc/envoy/envoy.yaml", "--log-level", "warn"]
    volumes:
      - ./envoy.yaml:/etc/envoy/envoy.yaml:ro
    ports:
      - "8000:8000"
      - "50051:50051"
      - "127.0.0.1:9901:9901"
    depends_on:
      planner:
        condition: service_healthy
    restart: unless-stopped

  prometheus:
    image: prom/prometheus:v2.55.1
    command:
      - --config.file=/etc/prometheus/prometheus.yml
      - --storage.tsdb.retention.time=7d
    volumes:
      - ./prometheus.yml:/etc/prometheus/prometheus.yml:ro
      - prometheus-data:/prometheus
    ports:
      - "9090:9090"
    restart: unless-stopped

  grafana:
    image: grafana/grafana:11.3.0
    environment:
      GF_SECURITY_ADMIN_PASSWORD: ${GRAFANA_ADMIN_PASSWORD:-admin}
      GF_AUTH_ANONYMOUS_ENABLED: "true"
      GF_AUTH_ANONYMOUS_ORG_ROLE: Viewer
      GF_DASHBOARDS_DEFAULT_HOME_DASHBOARD_PATH: /var/lib/grafana/dashboards/trajplan.json
    volumes:
      - ./grafana/provisioning:/etc/grafana/provisioning:ro
      - ./grafana/dashboards:/var/lib/grafana/dashboards:ro
      - grafana-data:/var/lib/grafana
    ports:
      - "3000:3000"
    depends_on:
      - prometheus
    restart: unless-stopped

volumes:
  prometheus-data:
  grafana-data:
