// SPDX-License-Identifier: Apache-2.0

#include "client/connection.h"

#include <utility>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/textproto.h"
#include "grpcpp/create_channel.h"
#include "grpcpp/security/credentials.h"
#include "grpcpp/support/client_interceptor.h"

namespace diverlink::client {
namespace {

// ReadTextFile, with what the file is for in the error.
absl::Status ReadFile(absl::string_view what, const std::string& path,
                      std::string& out) {
  if (absl::Status s = ReadTextFile(path, out); !s.ok()) {
    return absl::Status(s.code(), absl::StrCat(what, ": ", s.message()));
  }
  return absl::OkStatus();
}

// Adds the bearer token to every call's initial metadata. (Call
// credentials would do it only over TLS; a token on a loopback plaintext
// channel must travel too.)
class BearerToken final : public grpc::experimental::Interceptor {
 public:
  explicit BearerToken(const std::string& header) : header_(header) {}
  void Intercept(
      grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            grpc::experimental::InterceptionHookPoints::
                PRE_SEND_INITIAL_METADATA)) {
      methods->GetSendInitialMetadata()->emplace("authorization", header_);
    }
    methods->Proceed();
  }

 private:
  const std::string& header_;
};

class BearerTokenFactory final
    : public grpc::experimental::ClientInterceptorFactoryInterface {
 public:
  explicit BearerTokenFactory(std::string token)
      : header_(absl::StrCat("Bearer ", token)) {}
  grpc::experimental::Interceptor* CreateClientInterceptor(
      grpc::experimental::ClientRpcInfo*) override {
    return new BearerToken(header_);
  }

 private:
  const std::string header_;  // Outlives the calls: the channel owns us.
};

}  // namespace

absl::StatusOr<std::shared_ptr<grpc::Channel>> OpenChannel(
    const ConnectionOptions& options, grpc::ChannelArguments arguments) {
  std::shared_ptr<grpc::ChannelCredentials> credentials =
      grpc::InsecureChannelCredentials();
  if (options.tls_cert_file.empty() != options.tls_key_file.empty()) {
    return absl::InvalidArgumentError(
        "TLS client certificate and key go together: give both or neither");
  }
  if (!options.tls_cert_file.empty() && options.tls_ca_file.empty()) {
    return absl::InvalidArgumentError(
        "a TLS client certificate needs the CA that signed the server's "
        "(tls_ca)");
  }
  if (!options.tls_ca_file.empty() &&
      !absl::StartsWith(options.address, "unix:")) {
    grpc::SslCredentialsOptions ssl;
    if (absl::Status s =
            ReadFile("TLS CA file", options.tls_ca_file, ssl.pem_root_certs);
        !s.ok()) {
      return s;
    }
    if (!options.tls_cert_file.empty()) {
      if (absl::Status s = ReadFile("TLS certificate file",
                                    options.tls_cert_file, ssl.pem_cert_chain);
          !s.ok()) {
        return s;
      }
      if (absl::Status s = ReadFile("TLS key file", options.tls_key_file,
                                    ssl.pem_private_key);
          !s.ok()) {
        return s;
      }
    }
    credentials = grpc::SslCredentials(ssl);
    if (!options.tls_server_name.empty())
      arguments.SetSslTargetNameOverride(options.tls_server_name);
  }
  std::vector<
      std::unique_ptr<grpc::experimental::ClientInterceptorFactoryInterface>>
      interceptors;
  if (!options.token_file.empty()) {
    std::string token;
    if (absl::Status s = ReadFile("token file", options.token_file, token);
        !s.ok()) {
      return s;
    }
    token = std::string(absl::StripAsciiWhitespace(token));
    if (token.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("token file ", options.token_file, ": is empty"));
    }
    interceptors.push_back(
        std::make_unique<BearerTokenFactory>(std::move(token)));
  }
  return grpc::experimental::CreateCustomChannelWithInterceptors(
      options.address, credentials, arguments, std::move(interceptors));
}

}  // namespace diverlink::client
