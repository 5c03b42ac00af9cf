// SPDX-License-Identifier: Apache-2.0

#include "client/connection_flags.h"

#include "absl/flags/flag.h"

ABSL_FLAG(std::string, tls_ca, "",
          "PEM CA certificates that signed the server's; set: connect with "
          "TLS.");
ABSL_FLAG(std::string, tls_cert, "",
          "PEM client certificate, for a server that asks for one (mTLS).");
ABSL_FLAG(std::string, tls_key, "", "PEM private key of --tls_cert.");
ABSL_FLAG(std::string, tls_server_name, "",
          "Name the server's certificate must carry, when not the address's "
          "host.");
ABSL_FLAG(std::string, token_file, "",
          "File holding this client's access token (server/access.proto).");

namespace diverlink::client {

ConnectionOptions WithConnectionFlags(ConnectionOptions base) {
  auto take = [](const absl::Flag<std::string>& flag, std::string& field) {
    if (std::string value = absl::GetFlag(flag); !value.empty())
      field = std::move(value);
  };
  take(FLAGS_tls_ca, base.tls_ca_file);
  take(FLAGS_tls_cert, base.tls_cert_file);
  take(FLAGS_tls_key, base.tls_key_file);
  take(FLAGS_tls_server_name, base.tls_server_name);
  take(FLAGS_token_file, base.token_file);
  return base;
}

}  // namespace diverlink::client
