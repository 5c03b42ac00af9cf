# SPDX-License-Identifier: Apache-2.0
# The public API, diverlink.v1.
diverlink_proto_library(diverlink_api_proto PROTOS diverlink/v1/diverlink.proto GRPC)
# The standard gRPC health service's client side (the server uses gRPC's own).
diverlink_proto_library(diverlink_health_proto PROTOS grpc/health/v1/health.proto GRPC)
