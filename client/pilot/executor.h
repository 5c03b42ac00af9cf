// SPDX-License-Identifier: Apache-2.0
//
// Executes the instructions the session's decoder emits
// (../shared/spec/gestures.md) as a timeline of tasks:
//
// - STOP ... GO replaces whatever runs (the diver said stop). Its clauses
//   run in order; a clause with a duration ends after it, one without runs
//   until the next instruction. EXEC n runs program n's steps in order.
// - SNAP with a duration is a clause of its own: the robot keeps the task
//   before it (hovers when it is first: the program was stopped) and takes
//   snapshots. SNAP without a duration switches snapshots on together with
//   the clause before it, for the rest of the instruction (so "EXEC 2 AND
//   SNAP" snaps while program 2 runs).
// - CONTD ... GO keeps the running task: PARAM clauses apply at once, SNAP
//   clauses snap alongside (without a duration: until the running STOP
//   instruction ends, or when none runs until the next one).
// - When the last clause ends the robot returns to the default task.
//
// Every instruction and change of task is reported to the Listener.
// Not thread-safe.

#ifndef DIVERLINK_CLIENT_PILOT_EXECUTOR_H_
#define DIVERLINK_CLIENT_PILOT_EXECUTOR_H_

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "client/pilot/pilot_config.pb.h"
#include "diverlink/v1/diverlink.pb.h"

namespace diverlink::pilot {

// The user-editable tunable parameters (PARAM n), each bound to a named
// setting of the pilot, with a default, a step and bounds.
class Parameters {
 public:
  // The settings PARAM may bind, with their defaults.
  explicit Parameters(std::map<std::string, double> defaults);

  // Binds PARAM numbers to settings. INVALID_ARGUMENT naming the entry for
  // an unknown setting, a duplicate number, step <= 0 or min > max, or a
  // default outside [min, max].
  absl::Status Bind(const std::vector<Parameter>& table);

  double Get(const std::string& setting) const;
  // Applies INCREASE / DECREASE / DEFAULT to PARAM `number` and returns
  // the setting's new value. NOT_FOUND for an unbound number,
  // INVALID_ARGUMENT for an unknown action.
  absl::StatusOr<double> Apply(int number, const std::string& action);
  // The setting a PARAM number is bound to ("" when unbound).
  std::string SettingOf(int number) const;

 private:
  std::map<std::string, double> defaults_;
  std::map<std::string, double> values_;
  std::map<int, Parameter> table_;
};

// What the robot is doing at an instant.
struct Activity {
  Task task = HOVER;
  bool snapshots = false;
  // The instruction it comes from (0: the default task) and a description,
  // e.g. "EXEC 1 (survey) step 2/3: FORWARD".
  uint64_t instruction_id = 0;
  std::string description;

  bool operator==(const Activity& other) const {
    return task == other.task && snapshots == other.snapshots &&
           instruction_id == other.instruction_id &&
           description == other.description;
  }
};

class InstructionExecutor {
 public:
  class Listener {
   public:
    virtual ~Listener() = default;
    // An instruction was taken (or refused, with the reason).
    virtual void OnInstruction(absl::Time time, const v1::Instruction& in,
                               const absl::Status& outcome) = 0;
    virtual void OnActivity(absl::Time time, const Activity& activity) = 0;
    virtual void OnParameter(absl::Time time, int number,
                             const std::string& setting, double value) = 0;
  };

  // INVALID_ARGUMENT naming the entry for a duplicate program number, a
  // program without steps, a step without a task or an unknown
  // default_task.
  static absl::StatusOr<InstructionExecutor> Create(
      const std::vector<Program>& programs, Task default_task,
      Parameters* parameters, Listener* listener);

  // Starts `instruction` at `now`. An instruction that names an unknown
  // program or parameter, or a kind other than STOP and CONTD, is refused
  // whole (INVALID_ARGUMENT; nothing changes): a robot must not run half of
  // what the diver said.
  absl::Status Execute(const v1::Instruction& instruction, absl::Time now);

  // What to do at `now` (not before the previous call's time); reports a
  // change of activity to the listener.
  const Activity& At(absl::Time now);

 private:
  struct Segment {
    Task task;
    std::optional<absl::Duration> duration;  // nullopt: open-ended.
    bool snapshots;         // During this segment (SNAP for a duration).
    bool snapshots_onward;  // From this segment to the instruction's end.
    std::string description;
  };

  InstructionExecutor() = default;
  absl::StatusOr<std::vector<Segment>> Plan(
      const v1::Instruction& instruction) const;
  Activity Compute(absl::Time now) const;

  std::map<int, Program> programs_;
  Task default_task_ = FOLLOW;
  Parameters* parameters_ = nullptr;
  Listener* listener_ = nullptr;

  // The running STOP instruction.
  uint64_t instruction_id_ = 0;
  std::vector<Segment> segments_;
  absl::Time started_ = absl::InfinitePast();
  // CONTD snapshots: until this time, and/or while the STOP instruction
  // that ran when they were asked for still runs (0: none ran; then until
  // the next STOP instruction).
  std::optional<absl::Time> extra_snapshots_until_;
  std::optional<uint64_t> extra_snapshots_of_;

  Activity activity_;
  bool reported_ = false;
};

}  // namespace diverlink::pilot

#endif  // DIVERLINK_CLIENT_PILOT_EXECUTOR_H_
