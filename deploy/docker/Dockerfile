# SPDX-License-Identifier: Apache-2.0
#
# diverlinkd in a container: a build stage that compiles and installs the
# project under /opt/diverlink, and a slim runtime stage with only the shared
# libraries the installed binaries need. From the repository root:
#
#   docker build -f deploy/docker/Dockerfile -t diverlinkd .
#   docker run --rm -p 50051:50051 -p 9464:9464 diverlinkd
#
# The image's config (deploy/docker/diverlinkd.textproto) serves plaintext
# on 0.0.0.0:50051: publish the port on a private network only, or mount TLS
# material and a config that uses it (see that file). docs/deploy.md,
# "Container".

# ---- build ---------------------------------------------------------------
FROM debian:12-slim AS build

WORKDIR /src
# bootstrap.sh alone first, so that the package layer stays cached while
# the source changes.
COPY deploy/bootstrap.sh deploy/bootstrap.sh
RUN deploy/bootstrap.sh build
COPY . .
# Release build and `cmake --install` into /opt/diverlink (bin/, etc/diverlink/,
# share/diverlink/).
RUN deploy/install.sh /opt/diverlink

# ---- runtime -------------------------------------------------------------
FROM debian:12-slim AS runtime

COPY deploy/bootstrap.sh /tmp/bootstrap.sh
# Only the runtime libraries (gRPC, protobuf, OpenCV, ...), no compilers;
# the apt lists are dropped to keep the layer small.
RUN /tmp/bootstrap.sh runtime \
 && rm -rf /var/lib/apt/lists/* /tmp/bootstrap.sh

# A fixed uid/gid, so that Kubernetes' runAsUser (deploy/k8s/diverlinkd.yaml)
# and file ownership on mounted volumes can name it.
RUN groupadd --system --gid 10001 diverlink \
 && useradd --system --uid 10001 --gid diverlink --no-create-home \
      --home-dir /nonexistent --shell /usr/sbin/nologin diverlink

COPY --from=build /opt/diverlink /opt/diverlink
COPY deploy/docker/diverlinkd.textproto /etc/diverlink/diverlinkd.textproto

# Numeric, so that a runtime enforcing runAsNonRoot can check it: the
# diverlink user made above.
USER 10001:10001

# gRPC (the DiverLink API and grpc.health.v1) and Prometheus /metrics.
EXPOSE 50051 9464

# The standard gRPC health service, through the console (exit 0: SERVING).
# With TLS in the config, add --tls_ca (and --tls_server_name) here.
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s --retries=3 \
  CMD ["/opt/diverlink/bin/diverlink-console", "--server=127.0.0.1:50051", "health"]

# On SIGTERM diverlinkd reports NOT_SERVING, lets each stream finish its
# current frame, ends it with UNAVAILABLE and exits within shutdown_grace
# (5 s): keep `docker stop -t` above that (its default, 10 s, is).
STOPSIGNAL SIGTERM
ENTRYPOINT ["/opt/diverlink/bin/diverlinkd", "--config=/etc/diverlink/diverlinkd.textproto"]
