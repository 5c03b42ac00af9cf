// SPDX-License-Identifier: Apache-2.0
//
// How a client reaches diverlinkd: the address, TLS (the CA that signed the
// server's certificate; for mutual TLS the client's own certificate and
// key) and the bearer token every call then carries. The token is read from
// a file, never taken on a command line where `ps` would show it.

#ifndef DIVERLINK_CLIENT_CONNECTION_H_
#define DIVERLINK_CLIENT_CONNECTION_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "grpcpp/channel.h"
#include "grpcpp/support/channel_arguments.h"

namespace diverlink::client {

struct ConnectionOptions {
  std::string address;  // "host:port" or "unix:/path".
  // PEM CA certificates to verify the server with; set: TLS (TCP only: a
  // unix socket is plaintext, as the server serves it).
  std::string tls_ca_file;
  // PEM client certificate and key, for a server that asks for one (mTLS).
  std::string tls_cert_file;
  std::string tls_key_file;
  // The name the server's certificate must carry, when it is not the
  // address's host.
  std::string tls_server_name;
  // A file holding the token (surrounding whitespace ignored); empty: none.
  std::string token_file;
};

// A channel to `options.address`. NOT_FOUND naming a file that cannot be
// read, INVALID_ARGUMENT for a certificate without its key or an empty
// token file. Connecting happens on first use, as with any gRPC channel.
absl::StatusOr<std::shared_ptr<grpc::Channel>> OpenChannel(
    const ConnectionOptions& options,
    grpc::ChannelArguments arguments = grpc::ChannelArguments());

}  // namespace diverlink::client

#endif  // DIVERLINK_CLIENT_CONNECTION_H_
