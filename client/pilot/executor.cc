// SPDX-License-Identifier: Apache-2.0

#include "client/pilot/executor.h"

#include <algorithm>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/proto_time.h"

namespace diverlink::pilot {
namespace {

std::optional<absl::Duration> ClauseDuration(const v1::Clause& clause) {
  if (!clause.has_duration()) return std::nullopt;
  return FromProto(clause.duration());
}

std::string WithDuration(std::string text,
                         const std::optional<absl::Duration>& d) {
  if (d) absl::StrAppend(&text, " for ", absl::FormatDuration(*d));
  return text;
}

}  // namespace

Parameters::Parameters(std::map<std::string, double> defaults)
    : defaults_(std::move(defaults)), values_(defaults_) {}

absl::Status Parameters::Bind(const std::vector<Parameter>& table) {
  std::map<int, Parameter> bound;
  for (const Parameter& p : table) {
    const std::string where =
        absl::StrCat("parameter ", p.number(), " (", p.setting(), "): ");
    if (!defaults_.contains(p.setting())) {
      return absl::InvalidArgumentError(absl::StrCat(where, "no such setting"));
    }
    if (bound.contains(static_cast<int>(p.number()))) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, "number used twice"));
    }
    if (!(p.step() > 0) || p.min() > p.max()) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, "needs step > 0 and min <= max"));
    }
    const double d = defaults_.at(p.setting());
    if (d < p.min() || d > p.max()) {
      return absl::InvalidArgumentError(absl::StrCat(where, "its default ", d,
                                                     " lies outside [", p.min(),
                                                     ", ", p.max(), "]"));
    }
    bound[static_cast<int>(p.number())] = p;
  }
  table_ = std::move(bound);
  return absl::OkStatus();
}

double Parameters::Get(const std::string& setting) const {
  auto it = values_.find(setting);
  return it == values_.end() ? 0.0 : it->second;
}

std::string Parameters::SettingOf(int number) const {
  auto it = table_.find(number);
  return it == table_.end() ? "" : it->second.setting();
}

absl::StatusOr<double> Parameters::Apply(int number,
                                         const std::string& action) {
  auto it = table_.find(number);
  if (it == table_.end()) {
    return absl::NotFoundError(
        absl::StrCat("PARAM ", number, ": no parameter has that number"));
  }
  const Parameter& p = it->second;
  double& value = values_[p.setting()];
  if (action == "INCREASE") {
    value = std::min(p.max(), value + p.step());
  } else if (action == "DECREASE") {
    value = std::max(p.min(), value - p.step());
  } else if (action == "DEFAULT") {
    value = defaults_.at(p.setting());
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat("PARAM ", number, ": unknown action \"", action, "\""));
  }
  return value;
}

absl::StatusOr<InstructionExecutor> InstructionExecutor::Create(
    const std::vector<Program>& programs, Task default_task,
    Parameters* parameters, Listener* listener) {
  InstructionExecutor e;
  for (const Program& p : programs) {
    const std::string where =
        absl::StrCat("program ", p.number(), " (", p.name(), "): ");
    if (e.programs_.contains(static_cast<int>(p.number()))) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, "number used twice"));
    }
    if (p.step().empty()) {
      return absl::InvalidArgumentError(absl::StrCat(where, "has no steps"));
    }
    for (int i = 0; i < p.step_size(); ++i) {
      if (p.step(i).task() == TASK_UNSPECIFIED) {
        return absl::InvalidArgumentError(
            absl::StrCat(where, "step ", i + 1, " has no task"));
      }
    }
    e.programs_[static_cast<int>(p.number())] = p;
  }
  if (default_task != FOLLOW && default_task != HOVER) {
    return absl::InvalidArgumentError(absl::StrCat(
        "default_task must be FOLLOW or HOVER, got ", Task_Name(default_task)));
  }
  e.default_task_ = default_task;
  e.parameters_ = parameters;
  e.listener_ = listener;
  e.activity_.task = default_task;
  e.activity_.description = "default: " + Task_Name(default_task);
  return e;
}

absl::StatusOr<std::vector<InstructionExecutor::Segment>>
InstructionExecutor::Plan(const v1::Instruction& in) const {
  std::vector<Segment> plan;
  // The task a SNAP with a duration keeps: the one before it, else hover.
  auto current_task = [&plan] {
    return plan.empty() ? HOVER : plan.back().task;
  };
  size_t clause_start = 0;  // The first segment of the clause before.
  // A SNAP without a duration before any task: snapshots for the rest of
  // the instruction, from the first segment on (an open-ended hover of its
  // own would never let the clauses after it run).
  bool snap_from_start = false;
  for (const v1::Clause& clause : in.clauses()) {
    const std::optional<absl::Duration> duration = ClauseDuration(clause);
    const std::string& name = clause.task();
    const size_t first = plan.size();
    Task task;
    if (name == "SNAP") {
      if (duration) {
        plan.push_back({current_task(), duration, true, false,
                        WithDuration("SNAP", duration)});
      } else if (plan.empty()) {
        snap_from_start = true;
      } else {
        // Together with the clause before it, for the rest.
        plan[clause_start].snapshots_onward = true;
        for (size_t i = clause_start; i < plan.size(); ++i) {
          plan[i].description += " + SNAP";
        }
      }
    } else if (name == "EXEC") {
      auto it = programs_.find(clause.program());
      if (it == programs_.end()) {
        return absl::InvalidArgumentError(
            absl::StrCat("EXEC ", clause.program(), ": no such program"));
      }
      const Program& p = it->second;
      for (int i = 0; i < p.step_size(); ++i) {
        const Program::Step& step = p.step(i);
        std::optional<absl::Duration> d;
        if (step.has_duration()) d = FromProto(step.duration());
        plan.push_back(
            {step.task(), d, false, false,
             WithDuration(absl::StrCat("EXEC ", p.number(), " (", p.name(),
                                       ") step ", i + 1, "/", p.step_size(),
                                       ": ", Task_Name(step.task())),
                          d)});
      }
    } else if (name == "PARAM") {
      if (parameters_->SettingOf(clause.parameter()).empty()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "PARAM ", clause.parameter(), ": no parameter has that number"));
      }
      const std::string& action = clause.action();
      if (action != "INCREASE" && action != "DECREASE" && action != "DEFAULT") {
        return absl::InvalidArgumentError(absl::StrCat(
            "PARAM ", clause.parameter(), ": unknown action \"", action, "\""));
      }
      // Applied by Execute; takes no time.
    } else if (Task_Parse(name, &task) && task != FORWARD &&
               task != TASK_UNSPECIFIED) {
      plan.push_back(
          {task, duration, false, false, WithDuration(name, duration)});
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat("clause \"", name, "\": not a task this pilot runs"));
    }
    if (plan.size() > first) clause_start = first;
    // CONTD keeps the running program: a task or program of its own would
    // be silently dropped, so the instruction is refused instead.
    if (in.kind() == "CONTD" && plan.size() > first && !plan[first].snapshots) {
      return absl::InvalidArgumentError(
          absl::StrCat("clause \"", name,
                       "\": CONTD continues the running program; start "
                       "with STOP to switch tasks"));
    }
  }
  if (snap_from_start) {
    if (plan.empty()) {
      plan.push_back({HOVER, std::nullopt, false, true, "SNAP"});
    } else {
      plan.front().snapshots_onward = true;
      for (Segment& s : plan) s.description = "SNAP + " + s.description;
    }
  }
  return plan;
}

absl::Status InstructionExecutor::Execute(const v1::Instruction& in,
                                          absl::Time now) {
  absl::Status outcome;
  absl::StatusOr<std::vector<Segment>> plan;
  if (in.kind() != "STOP" && in.kind() != "CONTD") {
    outcome = absl::InvalidArgumentError(
        absl::StrCat("instruction \"", in.text(), "\": kind ", in.kind(),
                     " is not one this pilot runs (STOP or CONTD)"));
  } else {
    plan = Plan(in);
    if (!plan.ok()) {
      outcome = absl::InvalidArgumentError(absl::StrCat(
          "instruction \"", in.text(), "\": ", plan.status().message()));
    }
  }
  if (listener_) listener_->OnInstruction(now, in, outcome);
  if (!outcome.ok()) return outcome;

  for (const v1::Clause& clause : in.clauses()) {
    if (clause.task() != "PARAM") continue;
    absl::StatusOr<double> value =
        parameters_->Apply(clause.parameter(), clause.action());
    if (!value.ok()) return value.status();  // Plan checked number and action.
    if (listener_) {
      listener_->OnParameter(now, clause.parameter(),
                             parameters_->SettingOf(clause.parameter()),
                             *value);
    }
  }
  if (in.kind() == "STOP") {
    instruction_id_ = in.instruction_id();
    segments_ = std::move(*plan);
    started_ = now;
    extra_snapshots_until_.reset();
    extra_snapshots_of_.reset();
  } else {
    // CONTD: the running task goes on; its SNAP clauses snap alongside.
    for (const Segment& s : *plan) {
      if (!s.snapshots && !s.snapshots_onward) continue;
      if (s.duration) {
        extra_snapshots_until_ = now + *s.duration;
      } else {
        extra_snapshots_of_ = instruction_id_;
      }
    }
  }
  At(now);
  return absl::OkStatus();
}

Activity InstructionExecutor::Compute(absl::Time now) const {
  Activity a;
  a.task = default_task_;
  a.description = "default: " + Task_Name(default_task_);
  absl::Time begin = started_;
  for (size_t i = 0; i < segments_.size(); ++i) {
    const Segment& s = segments_[i];
    if (s.duration && now >= begin + *s.duration) {
      begin += *s.duration;
      continue;
    }
    a.task = s.task;
    a.instruction_id = instruction_id_;
    a.description = s.description;
    a.snapshots =
        s.snapshots ||
        std::any_of(segments_.begin(),
                    segments_.begin() + static_cast<long>(i) + 1,
                    [](const Segment& seg) { return seg.snapshots_onward; });
    break;
  }
  if ((extra_snapshots_until_ && now < *extra_snapshots_until_) ||
      (extra_snapshots_of_ && *extra_snapshots_of_ == a.instruction_id)) {
    a.snapshots = true;
  }
  return a;
}

const Activity& InstructionExecutor::At(absl::Time now) {
  Activity next = Compute(now);
  if (next.instruction_id == 0 && instruction_id_ != 0) {
    // The instruction ran to its end; CONTD snapshots tied to it end too.
    segments_.clear();
    instruction_id_ = 0;
  }
  if (!reported_ || !(next == activity_)) {
    activity_ = std::move(next);
    reported_ = true;
    if (listener_) listener_->OnActivity(now, activity_);
  }
  return activity_;
}

}  // namespace diverlink::pilot
