// SPDX-License-Identifier: Apache-2.0

#include "server/access.h"

#include <sys/stat.h>

#include <algorithm>
#include <set>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/textproto.h"
#include "openssl/crypto.h"
#include "openssl/sha.h"

namespace diverlink::server {
namespace {

constexpr size_t kMinTokenLength = 16;
constexpr absl::string_view kBearer = "Bearer ";

std::array<unsigned char, 32> Digest(absl::string_view token) {
  std::array<unsigned char, 32> digest;
  SHA256(reinterpret_cast<const unsigned char*>(token.data()), token.size(),
         digest.data());
  return digest;
}

bool Covers(const Caller& caller, absl::string_view robot_id) {
  return std::any_of(
      caller.robots.begin(), caller.robots.end(),
      [&](const std::string& r) { return r == "*" || r == robot_id; });
}

absl::Status Denied(const Caller& caller, absl::string_view why) {
  return absl::PermissionDeniedError(
      absl::StrCat("\"", caller.identity, "\" ", why));
}

}  // namespace

absl::StatusOr<std::unique_ptr<AccessPolicy>> AccessPolicy::FromFile(
    const std::string& path) {
  struct stat info;
  if (stat(path.c_str(), &info) != 0) {
    return absl::NotFoundError(
        absl::StrCat("access file ", path, ": cannot be read"));
  }
  if ((info.st_mode & (S_IRWXG | S_IRWXO)) != 0) {
    return absl::PermissionDeniedError(absl::StrCat(
        "access file ", path,
        ": holds tokens but other users may read or change it (chmod 600)"));
  }
  AccessFile file;
  if (absl::Status s = ReadTextProtoFile(path, file); !s.ok()) return s;
  return FromProto(file, path);
}

absl::StatusOr<std::unique_ptr<AccessPolicy>> AccessPolicy::FromProto(
    const AccessFile& file, absl::string_view source) {
  std::vector<Entry> entries;
  std::set<std::string> identities;
  std::set<std::array<unsigned char, 32>> digests;
  for (int i = 0; i < file.credential_size(); ++i) {
    const Credential& c = file.credential(i);
    auto bad = [&](absl::string_view why) {
      return absl::InvalidArgumentError(absl::StrCat(
          source, ": credential ", i + 1,
          c.identity().empty() ? "" : absl::StrCat(" (\"", c.identity(), "\")"),
          ": ", why));
    };
    if (c.identity().empty()) return bad("needs an identity");
    if (!identities.insert(c.identity()).second)
      return bad("identity used twice");
    if (c.role() == Credential::ROLE_UNSPECIFIED)
      return bad("needs a role (PILOT, CONSOLE or ADMIN)");
    if (c.token().size() < kMinTokenLength) {
      return bad(absl::StrCat("token must be at least ", kMinTokenLength,
                              " characters"));
    }
    const std::array<unsigned char, 32> digest = Digest(c.token());
    if (!digests.insert(digest).second)
      return bad("token used by another credential");
    if (c.role() == Credential::PILOT && c.robots().empty())
      return bad("a pilot needs the robots it may stream for (\"*\": any)");
    if (c.may_operate() && c.role() != Credential::CONSOLE)
      return bad("may_operate is for consoles");
    Caller caller;
    caller.identity = c.identity();
    caller.role = c.role();
    caller.robots.assign(c.robots().begin(), c.robots().end());
    caller.may_operate = c.may_operate();
    entries.push_back(Entry{digest, std::move(caller)});
  }
  if (entries.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(source, ": names no credential; nobody could call"));
  }
  return std::unique_ptr<AccessPolicy>(new AccessPolicy(std::move(entries)));
}

absl::StatusOr<const Caller*> AccessPolicy::Authenticate(
    absl::string_view authorization) const {
  if (authorization.empty()) {
    return absl::UnauthenticatedError(
        "this server needs a token: send \"authorization: Bearer TOKEN\"");
  }
  if (!absl::StartsWith(authorization, kBearer)) {
    return absl::UnauthenticatedError(
        "authorization: expected \"Bearer TOKEN\"");
  }
  const std::array<unsigned char, 32> digest =
      Digest(authorization.substr(kBearer.size()));
  // Every entry is compared, in constant time, so neither the time taken
  // nor an early exit tells how close a guess came.
  const Caller* found = nullptr;
  for (const Entry& e : entries_) {
    const bool same =
        CRYPTO_memcmp(e.token_digest.data(), digest.data(), digest.size()) == 0;
    if (same) found = &e.caller;
  }
  if (found == nullptr) return absl::UnauthenticatedError("unknown token");
  return found;
}

absl::Status Authorize(const Caller& caller, Action action,
                       const SessionTarget& target) {
  const bool own = !target.owner.empty() && target.owner == caller.identity;
  switch (caller.role) {
    case Credential::ADMIN:
      return absl::OkStatus();
    case Credential::PILOT:
      switch (action) {
        case Action::kAnalyze:
          return absl::OkStatus();
        case Action::kStream:
          if (!Covers(caller, target.robot_id)) {
            return Denied(caller, absl::StrCat("may not stream for robot \"",
                                               target.robot_id, "\""));
          }
          if (!target.owner.empty() && !own) {
            return Denied(caller,
                          "may not resume or take over a session another "
                          "identity opened");
          }
          return absl::OkStatus();
        case Action::kList:
          return Denied(caller, "is a pilot: listing sessions is for consoles");
        case Action::kRead:
        case Action::kClose:
          if (own) return absl::OkStatus();
          return Denied(caller, "may reach only the sessions it opened");
        case Action::kOperate:
          return Denied(caller,
                        "is a pilot: resetting a session or changing its "
                        "hold is for consoles");
      }
      break;
    case Credential::CONSOLE: {
      const bool covered =
          caller.robots.empty() || Covers(caller, target.robot_id);
      switch (action) {
        case Action::kStream:
        case Action::kAnalyze:
          return Denied(caller, "is a console: streaming is for pilots");
        case Action::kList:
          return absl::OkStatus();
        case Action::kRead:
          if (covered) return absl::OkStatus();
          return Denied(caller, absl::StrCat("may not see robot \"",
                                             target.robot_id, "\""));
        case Action::kOperate:
        case Action::kClose:
          if (!caller.may_operate)
            return Denied(caller, "may watch but not operate sessions");
          if (covered) return absl::OkStatus();
          return Denied(caller, absl::StrCat("may not operate robot \"",
                                             target.robot_id, "\""));
      }
      break;
    }
    default:
      break;
  }
  return Denied(caller, "has no role");
}

}  // namespace diverlink::server
