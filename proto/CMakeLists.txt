# SPDX-License-Identifier: Apache-2.0
# The public API, diverlink.v1.
diverlink_proto_library(diverlink_api_proto PROTOS diverlink/v1/diverlink.proto GRPC)
