// SPDX-License-Identifier: Apache-2.0

#include "server/session_registry.h"

#include <algorithm>
#include <random>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace diverlink::server {
namespace {

// Sessions taken out of the registry, closed when this goes out of scope.
struct ClosedAtScopeExit {
  ~ClosedAtScopeExit() {
    for (const auto& s : sessions) s->Close();
  }
  std::vector<std::shared_ptr<Session>> sessions;
};

}  // namespace

bool IsValidRobotName(const std::string& name) {
  if (name.size() > kMaxRobotNameLength) return false;
  for (char c : name) {
    const auto byte = static_cast<unsigned char>(c);
    if (byte < 0x20 || byte == 0x7f) return false;
  }
  return true;
}

bool IsValidSessionId(const std::string& id) {
  if (id.empty() || id.size() > 128) return false;
  for (char c : id) {
    if (!absl::ascii_isalnum(static_cast<unsigned char>(c)) && c != '.' &&
        c != '_' && c != '-') {
      return false;
    }
  }
  return true;
}

SessionRegistry::SessionRegistry(SessionDefaults defaults, int max_sessions,
                                 int max_per_owner, absl::Duration ttl)
    : defaults_(std::move(defaults)),
      max_sessions_(max_sessions),
      max_per_owner_(max_per_owner),
      ttl_(ttl) {}

std::string SessionRegistry::NewId() {
  // Unpredictable enough that a client cannot guess another robot's id, and
  // unique within this server.
  static thread_local std::mt19937_64 rng(std::random_device{}());
  return absl::StrFormat("s-%016x-%d", rng(), ++id_counter_);
}

absl::StatusOr<SessionRegistry::Attachment> SessionRegistry::Open(
    const v1::OpenSession& open, const std::string& owner,
    const Admission& admit, std::function<void()> cancel, absl::Time now) {
  if (!open.session_id().empty() && !IsValidSessionId(open.session_id())) {
    return absl::InvalidArgumentError(absl::StrCat(
        "open.session_id: \"", absl::CEscape(open.session_id().substr(0, 140)),
        "\" is not 1-128 characters of [A-Za-z0-9._-]"));
  }
  // Each session's listing and every log line of its open carry these.
  for (const auto& [field, value] :
       {std::pair{"open.robot.robot_id", &open.robot().robot_id()},
        std::pair{"open.robot.camera.camera_id",
                  &open.robot().camera().camera_id()}}) {
    if (!IsValidRobotName(*value)) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ": \"", absl::CEscape(value->substr(0, 140)),
                       "\" is not at most ", kMaxRobotNameLength,
                       " bytes without control characters"));
    }
  }
  // Declared before the lock, so that the sessions this open reaps are
  // closed, their watchers told, after the lock is released, as Reap does:
  // merely dropped, a watcher holding one would wait on it forever.
  ClosedAtScopeExit freed;
  std::string id = open.session_id();
  {
    MutexLock lock(&mu_);
    ReapLocked(now, freed.sessions);
    if (id.empty()) id = NewId();
    if (auto it = sessions_.find(id); it != sessions_.end()) {
      return Resume(it->second, open, admit, std::move(cancel));
    }
    if (absl::Status s = CheckRoomFor(owner, admit); !s.ok()) return s;
  }
  // Built outside the lock: a session's pipelines take tens of ms when the
  // cache has none to lend, and every other open, list and reap would wait.
  auto session = Session::Create(id, open, defaults_, now, owner);
  if (!session.ok()) return session.status();
  MutexLock lock(&mu_);
  ReapLocked(now, freed.sessions);
  // Another open of the same id may have got in meanwhile: this one then
  // finds its session, as it would have a moment later. The one built here
  // gives its pipelines back to the cache.
  if (auto it = sessions_.find(id); it != sessions_.end()) {
    return Resume(it->second, open, admit, std::move(cancel));
  }
  if (absl::Status s = CheckRoomFor(owner, admit); !s.ok()) return s;
  auto token = (*session)->Attach(std::move(cancel), false);
  if (!token.ok()) return token.status();
  sessions_.emplace(id, *session);
  return Attachment{*session, *token, /*resumed=*/false};
}

absl::StatusOr<SessionRegistry::Attachment> SessionRegistry::Resume(
    const std::shared_ptr<Session>& session, const v1::OpenSession& open,
    const Admission& admit, std::function<void()> cancel) {
  if (absl::Status s = admit(session.get()); !s.ok()) return s;
  auto token = session->Attach(std::move(cancel), open.take_over());
  if (!token.ok()) return token.status();
  return Attachment{session, *token, /*resumed=*/true};
}

absl::Status SessionRegistry::CheckRoomFor(const std::string& owner,
                                           const Admission& admit) {
  if (absl::Status s = admit(nullptr); !s.ok()) return s;
  if (static_cast<int>(sessions_.size()) >= max_sessions_) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "the server has ", sessions_.size(), " live sessions (max_sessions ",
        max_sessions_, "); close one or wait for a detached one to expire"));
  }
  if (!owner.empty()) {
    const auto owned = std::count_if(
        sessions_.begin(), sessions_.end(),
        [&](const auto& entry) { return entry.second->owner() == owner; });
    if (owned >= max_per_owner_) {
      return absl::ResourceExhaustedError(absl::StrCat(
          "\"", owner, "\" has ", owned,
          " live sessions (max_sessions_per_identity ", max_per_owner_,
          "); close one or wait for a detached one to expire"));
    }
  }
  return absl::OkStatus();
}

void SessionRegistry::Detach(const Attachment& attachment, absl::Time now) {
  attachment.session->Detach(attachment.token, now, ttl_);
}

absl::StatusOr<std::shared_ptr<Session>> SessionRegistry::Find(
    const std::string& id, absl::Time now) {
  MutexLock lock(&mu_);
  auto it = sessions_.find(id);
  if (it == sessions_.end() || it->second->Expired(now)) {
    return absl::NotFoundError(absl::StrCat("no live session \"", id, "\""));
  }
  return it->second;
}

std::vector<std::shared_ptr<Session>> SessionRegistry::List(absl::Time now) {
  std::vector<std::shared_ptr<Session>> out;
  MutexLock lock(&mu_);
  for (const auto& [id, s] : sessions_) {
    if (!s->Expired(now)) out.push_back(s);
  }
  return out;
}

absl::Status SessionRegistry::Close(const std::string& id) {
  std::shared_ptr<Session> session;
  {
    MutexLock lock(&mu_);
    auto it = sessions_.find(id);
    if (it == sessions_.end())
      return absl::NotFoundError(absl::StrCat("no live session \"", id, "\""));
    session = std::move(it->second);
    sessions_.erase(it);
  }
  session->Close();
  return absl::OkStatus();
}

void SessionRegistry::ReapLocked(absl::Time now,
                                 std::vector<std::shared_ptr<Session>>& freed) {
  for (auto it = sessions_.begin(); it != sessions_.end();) {
    if (it->second->Expired(now)) {
      freed.push_back(std::move(it->second));
      it = sessions_.erase(it);
    } else {
      ++it;
    }
  }
}

int SessionRegistry::Reap(absl::Time now) {
  // Closing (and freeing, when no stream still holds it) happens outside the
  // registry lock.
  ClosedAtScopeExit freed;
  MutexLock lock(&mu_);
  ReapLocked(now, freed.sessions);
  return static_cast<int>(freed.sessions.size());
}

void SessionRegistry::CloseAll() {
  std::map<std::string, std::shared_ptr<Session>> all;
  {
    MutexLock lock(&mu_);
    all.swap(sessions_);
  }
  for (const auto& [id, s] : all) s->Close();
}

size_t SessionRegistry::size() const {
  MutexLock lock(&mu_);
  return sessions_.size();
}

ServerMetrics::SessionCounts SessionRegistry::CountByState() const {
  MutexLock lock(&mu_);
  ServerMetrics::SessionCounts counts;
  for (const auto& [id, session] : sessions_) {
    ++(session->attached() ? counts.attached : counts.detached);
  }
  return counts;
}

}  // namespace diverlink::server
