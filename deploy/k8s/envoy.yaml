# SPDX-License-Identifier: Apache-2.0
#
# Envoy's bootstrap (v3 API, Envoy 1.27): the front door of the cluster's
# diverlinkd replicas. kustomization.yaml turns it into the ConfigMap
# envoy-config, mounted at /etc/envoy by envoy-deployment.yaml.
#
# A session's decoder lives in one replica's memory, so every call for one
# session must reach the same replica: the route hashes the gRPC metadata
# header diverlink-session-id onto a ring of the replicas (RING_HASH). Every
# Envoy pod builds the same ring from the same replica addresses, so the
# choice does not depend on which Envoy a robot reached. A call without the
# header (ListSessions, AnalyzeImage, a session the server names) goes to a
# random replica.
admin:
  # Loopback only: the admin interface can stop Envoy and change its health.
  # The `ready` listener below passes /ready and /stats/prometheus through.
  address:
    socket_address: {address: 127.0.0.1, port_value: 9901}

static_resources:
  listeners:
  - name: grpc
    address:
      socket_address: {address: 0.0.0.0, port_value: 8080}
    filter_chains:
    - filters:
      - name: envoy.filters.network.http_connection_manager
        typed_config:
          "@type": type.googleapis.com/envoy.extensions.filters.network.http_connection_manager.v3.HttpConnectionManager
          stat_prefix: grpc
          # gRPC is HTTP/2; AUTO also takes h2c with prior knowledge, which
          # is what plaintext gRPC clients send.
          codec_type: AUTO
          http2_protocol_options:
            max_concurrent_streams: 128
            # Finds robots whose link died without a FIN.
            connection_keepalive: {interval: 30s, timeout: 10s}
          # StreamSession and WatchSession last a whole dive, and a watch on
          # a detached session may carry nothing for its 60 s TTL and more:
          # no idle timeout on streams (Envoy's default is 5 minutes).
          stream_idle_timeout: 0s
          access_log:
          - name: envoy.access_loggers.stdout
            typed_config:
              "@type": type.googleapis.com/envoy.extensions.access_loggers.stream.v3.StdoutAccessLog
          route_config:
            name: diverlink
            virtual_hosts:
            - name: diverlink
              domains: ["*"]
              routes:
              # Every gRPC call (content-type application/grpc): the
              # DiverLink API, health and reflection.
              - match:
                  prefix: /
                  grpc: {}
                route:
                  cluster: diverlinkd
                  # No route timeout (Envoy's default, 15 s, would end every
                  # stream); clients set their own gRPC deadlines.
                  timeout: 0s
                  hash_policy:
                  - header:
                      header_name: diverlink-session-id
          http_filters:
          - name: envoy.filters.http.router
            typed_config:
              "@type": type.googleapis.com/envoy.extensions.filters.http.router.v3.Router
      # Downstream TLS. Over any network that is not trusted (the internet,
      # a boat's shared Wi-Fi) Envoy must terminate TLS: tokens and camera
      # frames cross in the clear otherwise. Create the Secret
      #   kubectl -n diverlink create secret tls diverlink-envoy-tls --cert=server.pem --key=server.key
      # (envoy-deployment.yaml mounts it at /etc/envoy-tls) and uncomment:
      # transport_socket:
      #   name: envoy.transport_sockets.tls
      #   typed_config:
      #     "@type": type.googleapis.com/envoy.extensions.transport_sockets.tls.v3.DownstreamTlsContext
      #     common_tls_context:
      #       alpn_protocols: ["h2"]
      #       tls_certificates:
      #       - certificate_chain: {filename: /etc/envoy-tls/tls.crt}
      #         private_key: {filename: /etc/envoy-tls/tls.key}

  # The kubelet's readiness probe and Prometheus reach these two admin
  # paths through this listener, and nothing else of the admin interface.
  - name: ready
    address:
      socket_address: {address: 0.0.0.0, port_value: 9902}
    filter_chains:
    - filters:
      - name: envoy.filters.network.http_connection_manager
        typed_config:
          "@type": type.googleapis.com/envoy.extensions.filters.network.http_connection_manager.v3.HttpConnectionManager
          stat_prefix: ready
          codec_type: AUTO
          route_config:
            name: ready
            virtual_hosts:
            - name: ready
              domains: ["*"]
              routes:
              - match: {path: /ready}
                route: {cluster: envoy_admin}
              - match: {path: /stats/prometheus}
                route: {cluster: envoy_admin}
          http_filters:
          - name: envoy.filters.http.router
            typed_config:
              "@type": type.googleapis.com/envoy.extensions.filters.http.router.v3.Router

  clusters:
  - name: diverlinkd
    # The headless Service diverlinkd (diverlinkd.yaml) resolves to every
    # ready pod; STRICT_DNS makes each address a host of the ring.
    type: STRICT_DNS
    dns_lookup_family: V4_ONLY
    dns_refresh_rate: 5s
    connect_timeout: 2s
    lb_policy: RING_HASH
    ring_hash_lb_config:
      # Thousands of points for at most 8 replicas: an even split, and a
      # change of the replica set moves about 1/N of the session ids.
      minimum_ring_size: 4096
      maximum_ring_size: 65536
    common_lb_config:
      # Never send calls to replicas that fail their health check (Envoy's
      # default "panic" routes to all hosts when under half are healthy): a
      # draining replica says NOT_SERVING and turns new streams away.
      healthy_panic_threshold: {value: 0}
    # A pod gone from the DNS answer leaves the ring at once, without
    # waiting for its health check to fail.
    ignore_health_on_host_removal: true
    # Each live stream holds one request for its whole life: raise the
    # default 1024 well above 8 replicas x 40 sessions x (1 + 8 watchers).
    circuit_breakers:
      thresholds:
      - max_connections: 4096
        max_requests: 4096
        max_pending_requests: 1024
    typed_extension_protocol_options:
      envoy.extensions.upstreams.http.v3.HttpProtocolOptions:
        "@type": type.googleapis.com/envoy.extensions.upstreams.http.v3.HttpProtocolOptions
        explicit_http_config:
          http2_protocol_options:
            # Finds a replica that vanished (killed pod, lost node) while
            # its streams were open.
            connection_keepalive: {interval: 30s, timeout: 10s}
    # grpc.health.v1 of each replica, service "" (the server as a whole).
    # SIGTERM turns it NOT_SERVING: two failed checks (about 4 s) take the
    # replica off the ring, while its open streams finish their frame.
    health_checks:
    - timeout: 1s
      interval: 2s
      no_traffic_interval: 5s
      unhealthy_threshold: 2
      healthy_threshold: 1
      grpc_health_check: {}
    load_assignment:
      cluster_name: diverlinkd
      endpoints:
      - lb_endpoints:
        - endpoint:
            address:
              # service.namespace (kustomization.yaml); the port is the pods'
              # own (a headless Service maps none).
              socket_address:
                address: diverlinkd.diverlink.svc.cluster.local
                port_value: 50051

  - name: envoy_admin
    type: STATIC
    connect_timeout: 1s
    load_assignment:
      cluster_name: envoy_admin
      endpoints:
      - lb_endpoints:
        - endpoint:
            address:
              socket_address: {address: 127.0.0.1, port_value: 9901}
