// SPDX-License-Identifier: Apache-2.0
//
// All live sessions by id: opening, resuming and taking over sessions,
// enforcing the session cap, and freeing detached sessions after their TTL.
// Thread-safe.

#ifndef DIVERLINK_SERVER_SESSION_REGISTRY_H_
#define DIVERLINK_SERVER_SESSION_REGISTRY_H_

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "common/mutex.h"
#include "diverlink/v1/diverlink.pb.h"
#include "server/server_metrics.h"
#include "server/session.h"

namespace diverlink::server {

class SessionRegistry {
 public:
  // At most `max_sessions` live sessions, and `max_per_owner` opened by
  // one identity (sessions without an owner count only towards the first).
  SessionRegistry(SessionDefaults defaults, int max_sessions, int max_per_owner,
                  absl::Duration ttl);

  SessionRegistry(const SessionRegistry&) = delete;
  SessionRegistry& operator=(const SessionRegistry&) = delete;

  struct Attachment {
    std::shared_ptr<Session> session;
    uint64_t token;  // For Detach.
    bool resumed;
  };

  // Decides whether a caller may open (existing: null) or resume or take
  // over (the live session) what an open names; a non-OK status refuses.
  using Admission = std::function<absl::Status(const Session* existing)>;

  // Opens the session `open` names for `owner` (the caller's identity; ""
  // without authentication), or resumes it when it is live and detached,
  // once `admit` allows it. `cancel` ends the calling stream (on take-over
  // or close). INVALID_ARGUMENT for a bad id, ALREADY_EXISTS when attached
  // elsewhere (without take_over), RESOURCE_EXHAUSTED at the session cap
  // or the owner's,
  // what `admit` refuses, or whatever Session::Create refuses.
  absl::StatusOr<Attachment> Open(const v1::OpenSession& open,
                                  const std::string& owner,
                                  const Admission& admit,
                                  std::function<void()> cancel, absl::Time now);

  // The stream of `attachment` ended; its session waits `ttl` for a resume.
  void Detach(const Attachment& attachment, absl::Time now);

  // NOT_FOUND when there is no live session `id`.
  absl::StatusOr<std::shared_ptr<Session>> Find(const std::string& id,
                                                absl::Time now);

  // Live sessions, ordered by id.
  std::vector<std::shared_ptr<Session>> List(absl::Time now);

  // Closes and frees session `id`; NOT_FOUND when there is none.
  absl::Status Close(const std::string& id);

  // Frees detached sessions past their TTL; returns how many.
  int Reap(absl::Time now);

  // Closes every session (server shutdown).
  void CloseAll();

  size_t size() const;
  // Live sessions with a stream attached, and without.
  ServerMetrics::SessionCounts CountByState() const;

 private:
  std::string NewId() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Attaches to the live `session` an open names, once `admit` allows it.
  absl::StatusOr<Attachment> Resume(const std::shared_ptr<Session>& session,
                                    const v1::OpenSession& open,
                                    const Admission& admit,
                                    std::function<void()> cancel)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // OK when `admit` allows a new session for `owner` and the caps have room.
  absl::Status CheckRoomFor(const std::string& owner, const Admission& admit)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void ReapLocked(absl::Time now, std::vector<std::shared_ptr<Session>>& freed)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const SessionDefaults defaults_;
  const int max_sessions_;
  const int max_per_owner_;
  const absl::Duration ttl_;
  mutable Mutex mu_;
  std::map<std::string, std::shared_ptr<Session>> sessions_
      ABSL_GUARDED_BY(mu_);
  uint64_t id_counter_ ABSL_GUARDED_BY(mu_) = 0;
};

// A valid session id: 1-128 characters of [A-Za-z0-9._-].
bool IsValidSessionId(const std::string& id);

// A valid robot or camera id: at most kMaxRobotNameLength bytes, no control
// characters (a newline would forge a log line); may be empty.
inline constexpr size_t kMaxRobotNameLength = 128;
bool IsValidRobotName(const std::string& name);

}  // namespace diverlink::server

#endif  // DIVERLINK_SERVER_SESSION_REGISTRY_H_
