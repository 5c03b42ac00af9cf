// SPDX-License-Identifier: Apache-2.0
//
// The project's mutex: the part of absl::Mutex's interface diverlink uses,
// built on std::mutex and std::condition_variable.
//
// Why not absl::Mutex itself: Debian's libabsl is not built with
// -fsanitize=thread, so ThreadSanitizer cannot see its lock and unlock and
// reads every access under it as a race. pthread mutexes and condition
// variables are intercepted by every sanitizer runtime, so with this class
// the TSan build checks diverlink's own locking.
//
// Semantics follow absl::Mutex: Await(condition) may be called with the
// lock held and returns with it held once the condition is true, and
// conditions are re-checked whenever the lock is released, so writers never
// signal. Waking costs nothing while nobody waits. Clang's thread-safety
// analysis (-Wthread-safety) treats it exactly as it treats absl::Mutex.

#ifndef DIVERLINK_COMMON_MUTEX_H_
#define DIVERLINK_COMMON_MUTEX_H_

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <mutex>

#include "absl/base/thread_annotations.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"

namespace diverlink {

class ABSL_LOCKABLE Mutex {
 public:
  Mutex() = default;
  Mutex(const Mutex&) = delete;
  Mutex& operator=(const Mutex&) = delete;

  void Lock() ABSL_EXCLUSIVE_LOCK_FUNCTION() { mu_.lock(); }

  // Wakes the threads waiting in Await, which re-check their conditions.
  // Notified before unlocking: a woken waiter may destroy this mutex (a
  // Notification on its stack) as soon as it can lock it.
  void Unlock() ABSL_UNLOCK_FUNCTION() {
    if (waiters_ > 0) changed_.notify_all();
    mu_.unlock();
  }

  // Blocks until `condition()` is true. The lock is released while waiting
  // and held when the condition is evaluated and on return.
  template <typename Condition>
  void Await(Condition condition) ABSL_EXCLUSIVE_LOCKS_REQUIRED(this) {
    WaitUntil(condition, std::chrono::steady_clock::time_point::max());
  }

  // As Await, but gives up at `deadline`; returns the condition's value.
  template <typename Condition>
  bool AwaitWithDeadline(Condition condition, absl::Time deadline)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(this) {
    return AwaitWithTimeout(condition, deadline - absl::Now());
  }

  // As Await, but gives up after `timeout`; returns the condition's value.
  template <typename Condition>
  bool AwaitWithTimeout(Condition condition, absl::Duration timeout)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(this) {
    const auto now = std::chrono::steady_clock::now();
    const auto limit = std::chrono::steady_clock::time_point::max() - now;
    const auto wait =
        timeout >= absl::FromChrono(limit)
            ? limit
            : std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                  absl::ToChronoNanoseconds(
                      std::max(timeout, absl::ZeroDuration())));
    return WaitUntil(condition, now + wait);
  }

 private:
  // Outside the analysis: it hands mu_ to the condition variable and back.
  template <typename Condition>
  bool WaitUntil(Condition& condition,
                 std::chrono::steady_clock::time_point deadline)
      ABSL_NO_THREAD_SAFETY_ANALYSIS {
    if (condition()) return true;
    ++waiters_;
    // The caller holds mu_; the unique_lock borrows it for the wait and
    // gives it back.
    std::unique_lock<std::mutex> lock(mu_, std::adopt_lock);
    const bool met = deadline == std::chrono::steady_clock::time_point::max()
                         ? (changed_.wait(lock, condition), true)
                         : changed_.wait_until(lock, deadline, condition);
    lock.release();
    --waiters_;
    return met;
  }

  std::mutex mu_;
  std::condition_variable changed_;
  int waiters_ = 0;  // Under mu_.
};

// Holds `mu` for the scope.
class ABSL_SCOPED_LOCKABLE MutexLock {
 public:
  explicit MutexLock(Mutex* mu) ABSL_EXCLUSIVE_LOCK_FUNCTION(mu) : mu_(mu) {
    mu_->Lock();
  }
  ~MutexLock() ABSL_UNLOCK_FUNCTION() { mu_->Unlock(); }
  MutexLock(const MutexLock&) = delete;
  MutexLock& operator=(const MutexLock&) = delete;

 private:
  Mutex* const mu_;
};

// A one-shot event, like absl::Notification, on Mutex.
class Notification {
 public:
  void Notify() {
    MutexLock lock(&mu_);
    notified_ = true;
  }

  // True once notified; waits at most `timeout` for it.
  bool WaitForNotificationWithTimeout(absl::Duration timeout) {
    MutexLock lock(&mu_);
    return mu_.AwaitWithTimeout(
        [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return notified_; },
        timeout);
  }

 private:
  Mutex mu_;
  bool notified_ ABSL_GUARDED_BY(mu_) = false;
};

}  // namespace diverlink

#endif  // DIVERLINK_COMMON_MUTEX_H_
