// SPDX-License-Identifier: Apache-2.0
//
// The command-line flags every diverlink client shares for reaching the
// server: --tls_ca, --tls_cert, --tls_key, --tls_server_name and
// --token_file (see ConnectionOptions).

#ifndef DIVERLINK_CLIENT_CONNECTION_FLAGS_H_
#define DIVERLINK_CLIENT_CONNECTION_FLAGS_H_

#include <string>

#include "client/connection.h"

namespace diverlink::client {

// `base` with the fields the flags set (non-empty) replaced.
ConnectionOptions WithConnectionFlags(ConnectionOptions base);

}  // namespace diverlink::client

#endif  // DIVERLINK_CLIENT_CONNECTION_FLAGS_H_
