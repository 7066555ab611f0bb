# Envoy in front of the planner replicas (docker/compose.yml service "lb").
#
# gRPC keeps one long-lived HTTP/2 connection per client, so balancing connections would pin each client to
# one replica. Envoy terminates HTTP/1.1 and HTTP/2 and balances every request (every gRPC call) on its own,
# LEAST_REQUEST over the replicas that pass their health check. STRICT_DNS clusters re-resolve the compose DNS
# name "planner" every 5 s; each A record (one per replica) becomes a host, so `--scale planner=N` takes effect
# without a restart.
admin:
  address:
    socket_address: {address: 0.0.0.0, port_value: 9901}

static_resources:
  listeners:
    - name: rest
      address:
        socket_address: {address: 0.0.0.0, port_value: 8000}
      filter_chains:
        - filters:
            - name: envoy.filters.network.http_connection_manager
              typed_config:
                "@type": type.googleapis.com/envoy.extensions.filters.network.http_connection_manager.v3.HttpConnectionManager
                stat_prefix: rest
                codec_type: AUTO
                route_config:
                  name: rest
                  virtual_hosts:
                    - name: planner
                      domains: ["*"]
                      routes:
                        - match: {prefix: "/"}
                          route:
                            cluster: planner_rest
                            timeout: 60s
                            retry_policy:
                              retry_on: connect-failure,refused-stream,reset
                              num_retries: 2
                http_filters:
                  - name: envoy.filters.http.router
                    typed_config:
                      "@type": type.googleapis.com/envoy.extensions.filters.http.router.v3.Router

    - name: grpc
      address:
        socket_address: {address: 0.0.0.0, port_value: 50051}
      filter_chains:
        - filters:
            - name: envoy.filters.network.http_connection_manager
              typed_config:
                "@type": type.googleapis.com/envoy.extensions.filters.network.http_connection_manager.v3.HttpConnectionManager
                stat_prefix: grpc
                codec_type: HTTP2
                route_config:
                  name: grpc
                  virtual_hosts:
                    - name: planner
                      domains: ["*"]
                      routes:
                        - match: {prefix: "/"}
                          route:
                            cluster: planner_grpc
                            timeout: 0s
                            max_stream_duration:
                              grpc_timeout_header_max: 60s
                            retry_policy:
                              retry_on: connect-failure,refused-stream,unavailable
                              num_retries: 2
                http_filters:
                  - name: envoy.filters.http.router
                    typed_config:
                      "@type": type.googleapis.com/envoy.extensions.filters.http.router.v3.Router

  clusters:
    - name: planner_rest
      type: STRICT_DNS
      dns_lookup_family: V4_ONLY
      dns_refresh_rate: 5s
      respect_dns_ttl: false
      lb_policy: LEAST_REQUEST
      connect_timeout: 1s
      load_assignment:
        cluster_name: planner_rest
        endpoints:
          - lb_endpoints:
              - endpoint:
                  address:
                    socket_address: {address: planner, port_value: 8000}
      health_checks:
        - timeout: 2s
          interval: 5s
          unhealthy_threshold: 2
          healthy_threshold: 1
          http_health_check:
            path: /readyz

    - name: planner_grpc
      type: STRICT_DNS
      dns_lookup_family: V4_ONLY
      dns_refresh_rate: 5s
      respect_dns_ttl: false
      lb_policy: LEAST_REQUEST
      connect_timeout: 1s
      typed_extension_protocol_options:
        envoy.extensions.upstreams.http.v3.HttpProtocolOptions:
          "@type": type.googleapis.com/envoy.extensions.upstreams.http.v3.HttpProtocolOptions
          explicit_http_config:
            http2_protocol_options: {}
      load_assignment:
        cluster_name: planner_grpc
        endpoints:
          - lb_endpoints:
              - endpoint:
                  address:
                    socket_address: {address: planner, port_value: 50051}
      health_checks:
        - timeout: 2s
          interval: 5s
          unhealthy_threshold: 2
          healthy_threshold: 1
          grpc_health_check: {}
