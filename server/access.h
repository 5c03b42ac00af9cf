// SPDX-License-Identifier: Apache-2.0
//
// Who may call what. An AccessPolicy holds the credentials of the access
// file (server/access.proto): each bearer token names an identity with a
// role (pilot, console, admin) and the robots it covers. Authenticate maps a
// token to its caller in time independent of the token's content;
// Authorize decides one action on one session. No gRPC here: the service
// passes in the metadata value and maps the statuses.
//
// Thread-safe once built (immutable).

#ifndef DIVERLINK_SERVER_ACCESS_H_
#define DIVERLINK_SERVER_ACCESS_H_

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "server/access.pb.h"

namespace diverlink::server {

// One authenticated caller.
struct Caller {
  std::string identity;
  Credential::Role role = Credential::ROLE_UNSPECIFIED;
  std::vector<std::string> robots;
  bool may_operate = false;
};

enum class Action {
  kStream,   // Open, resume or take over a session (StreamSession).
  kAnalyze,  // AnalyzeImage.
  kList,     // ListSessions (which then shows what kRead allows).
  kRead,     // GetSession, WatchSession, a session in ListSessions.
  kOperate,  // ResetSession, UpdateSession.
  kClose,    // CloseSession.
};

// The session an action is on: its robot and who opened it ("" for a
// session that does not exist yet).
struct SessionTarget {
  absl::string_view robot_id;
  absl::string_view owner;
};

class AccessPolicy {
 public:
  // Reads and checks an access file. NOT_FOUND when it cannot be read,
  // PERMISSION_DENIED when users other than its owner may read it,
  // INVALID_ARGUMENT "path:..." for a malformed file, a short or repeated
  // token, a repeated identity or a pilot without robots.
  static absl::StatusOr<std::unique_ptr<AccessPolicy>> FromFile(
      const std::string& path);
  // The same checks on a parsed file; `source` names it in errors.
  static absl::StatusOr<std::unique_ptr<AccessPolicy>> FromProto(
      const AccessFile& file, absl::string_view source);

  // The caller an `authorization` metadata value ("Bearer TOKEN") names.
  // UNAUTHENTICATED when it is missing, malformed or names no credential;
  // the message never repeats the token.
  absl::StatusOr<const Caller*> Authenticate(
      absl::string_view authorization) const;

  size_t size() const { return entries_.size(); }

 private:
  struct Entry {
    std::array<unsigned char, 32> token_digest;
    Caller caller;
  };
  explicit AccessPolicy(std::vector<Entry> entries)
      : entries_(std::move(entries)) {}

  const std::vector<Entry> entries_;
};

// Whether `caller` may do `action` on `target`: OK or PERMISSION_DENIED
// saying why (naming the identity, never the token).
absl::Status Authorize(const Caller& caller, Action action,
                       const SessionTarget& target);

}  // namespace diverlink::server

#endif  // DIVERLINK_SERVER_ACCESS_H_
