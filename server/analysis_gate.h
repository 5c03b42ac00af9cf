// SPDX-License-Identifier: Apache-2.0
//
// Lets at most `slots` frames be analysed at once across all streams, and
// admits the waiting ones in the order they came.
//
// Why: every stream analyses its frames on its own thread. Near capacity,
// with S streams busy on C cores, the kernel shares the cores among all S
// threads, so each frame takes S/C times its own work and a burst of frames
// all finish at the burst's end: the latency tail grows with the number of
// sessions. Admitting C at a time, first come first served, gives the same
// throughput while each frame, once admitted, runs at full speed.

#ifndef DIVERLINK_SERVER_ANALYSIS_GATE_H_
#define DIVERLINK_SERVER_ANALYSIS_GATE_H_

#include <condition_variable>
#include <deque>
#include <mutex>

namespace diverlink::server {

class AnalysisGate {
 public:
  explicit AnalysisGate(int slots) : free_(slots < 1 ? 1 : slots) {}

  AnalysisGate(const AnalysisGate&) = delete;
  AnalysisGate& operator=(const AnalysisGate&) = delete;

  // A slot, held for the pass's lifetime; moving hands it on.
  class [[nodiscard]] Pass {
   public:
    Pass(Pass&& other) noexcept : gate_(other.gate_) { other.gate_ = nullptr; }
    Pass& operator=(Pass&&) = delete;
    ~Pass() {
      if (gate_ != nullptr) gate_->Leave();
    }

   private:
    friend class AnalysisGate;
    explicit Pass(AnalysisGate* gate) : gate_(gate) {}
    AnalysisGate* gate_;
  };

  // Waits for a slot; earlier callers get theirs first.
  Pass Enter();

  // Callers waiting in Enter now.
  int Waiting();

 private:
  // Each waiter has its own condition variable, so a freed slot wakes
  // exactly the thread it goes to rather than every waiting stream.
  struct Waiter {
    std::condition_variable admitted_cv;
    bool admitted = false;
  };

  void Leave();

  // A plain std::mutex rather than common/mutex.h: the gate hands slots on
  // explicitly and needs no re-checked conditions.
  std::mutex mu_;
  int free_;                   // Under mu_.
  std::deque<Waiter*> queue_;  // Under mu_; oldest first.
};

}  // namespace diverlink::server

#endif  // DIVERLINK_SERVER_ANALYSIS_GATE_H_
