// SPDX-License-Identifier: Apache-2.0

#include "client/pilot/controller.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "absl/algorithm/container.h"
#include "absl/strings/str_cat.h"
#include "common/proto_time.h"

namespace diverlink::pilot {
namespace {

PidGains GainsFrom(const PidConfig& c) {
  PidGains g;
  g.kp = c.kp();
  g.ki = c.ki();
  g.kd = c.kd();
  g.derivative_filter_s = c.derivative_filter_s();
  g.output_min = c.output_min();
  g.output_max = c.output_max();
  return g;
}

// Moves `from` towards `to` by at most `step`, within the controls' range
// [-1, 1] (the links send what they are given).
double Slew(double from, double to, double step) {
  return std::clamp(from + std::clamp(to - from, -step, step), -1.0, 1.0);
}

// A detection the servo may follow: a NaN in a server's box (a network's
// overflow) would turn the PIDs' state, and every command after it, to NaN.
bool IsFinite(const v1::DiverDetection& d) {
  const v1::BoundingBox& b = d.normalized_box();
  return std::isfinite(d.confidence()) && std::isfinite(b.x_min()) &&
         std::isfinite(b.y_min()) && std::isfinite(b.x_max()) &&
         std::isfinite(b.y_max());
}

}  // namespace

std::map<std::string, double> TunableSettings(const PilotConfig& c) {
  return {{"target_size", c.servo().target_size()},
          {"turn_command", c.behaviours().turn_command()},
          {"heave_command", c.behaviours().heave_command()},
          {"forward_command", c.behaviours().forward_command()},
          {"max_speed", c.servo().speed().output_max()},
          {"snapshot_interval_s", c.snapshots().interval_s()}};
}

ServoSettings ServoSettingsFrom(const PilotConfig& c) {
  ServoSettings s;
  s.yaw = GainsFrom(c.servo().yaw());
  s.pitch = GainsFrom(c.servo().pitch());
  s.speed = GainsFrom(c.servo().speed());
  s.heave = GainsFrom(c.servo().heave());
  s.target_size = c.servo().target_size();
  s.aim_from_top = c.servo().aim_from_top();
  s.lost_hold = FromProto(c.servo().lost_hold());
  s.lost_decay = FromProto(c.servo().lost_decay());
  return s;
}

Controller::Controller(const PilotConfig& config, const ServoSettings& servo)
    : config_(config),
      watchdog_(FromProto(config.servo().watchdog())),
      signing_pause_(FromProto(config.servo().signing_pause())),
      parameters_(TunableSettings(config)),
      servo_(servo) {}

absl::StatusOr<std::unique_ptr<Controller>> Controller::Create(
    const PilotConfig& config, InstructionExecutor::Listener* listener) {
  const ServoSettings servo = ServoSettingsFrom(config);
  if (absl::Status s = ValidateServoSettings(servo); !s.ok()) return s;
  const ServoConfig& sc = config.servo();
  if (FromProto(sc.watchdog()) <= absl::ZeroDuration()) {
    return absl::InvalidArgumentError("servo.watchdog must be positive");
  }
  if (FromProto(sc.signing_pause()) <= absl::ZeroDuration()) {
    return absl::InvalidArgumentError("servo.signing_pause must be positive");
  }
  if (!(sc.max_command_rate() > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("servo.max_command_rate must be positive, got ",
                     sc.max_command_rate()));
  }
  for (double v :
       {config.behaviours().turn_command(), config.behaviours().heave_command(),
        config.behaviours().forward_command()}) {
    if (!(v >= 0 && v <= 1)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "behaviours: turn_command, heave_command and forward_command must "
          "be in [0, 1], got ",
          v));
    }
  }
  Task default_task;
  if (!Task_Parse(config.behaviours().default_task(), &default_task)) {
    return absl::InvalidArgumentError(
        absl::StrCat("behaviours.default_task: unknown task \"",
                     config.behaviours().default_task(), "\""));
  }
  std::unique_ptr<Controller> c(new Controller(config, servo));
  if (absl::Status s = c->parameters_.Bind(std::vector<Parameter>(
          config.parameter().begin(), config.parameter().end()));
      !s.ok()) {
    return s;
  }
  absl::StatusOr<InstructionExecutor> executor = InstructionExecutor::Create(
      std::vector<Program>(config.program().begin(), config.program().end()),
      default_task, &c->parameters_, listener);
  if (!executor.ok()) return executor.status();
  c->executor_.emplace(std::move(*executor));
  c->activity_ = c->executor_->At(absl::InfinitePast());
  return c;
}

void Controller::OnLinkDropped() { last_result_.reset(); }

void Controller::OnResult(const v1::FrameResult& result, absl::Time now) {
  last_result_ = now;
  if (result.status().code() != 0) return;
  const absl::Time captured =
      result.has_capture_time() ? FromProto(result.capture_time()) : now;
  // A hand alone is no sign of talking: the recognizer also reports hands
  // on a diver who swims. A held token the grammar can take (both hands,
  // read as a pair that goes somewhere from here) is, and so is a
  // half-signed instruction whose last token was accepted within
  // signing_pause: one stray token must not stop the robot until the
  // grammar abandons it. Only an accepted token restarts the pause; the
  // recognizer's strays on a swimmer are mostly held for a frame or two.
  // The count alone would miss a partial abandoned and a new token taken
  // on one frame; the event alone, a partial found on resuming a session.
  const v1::DecoderState& decoder = result.decoder();
  const bool token_held =
      decoder.has_held_token() && decoder.held_token_valid();
  const bool token_accepted =
      absl::c_any_of(result.events(), [](const v1::DecoderEvent& e) {
        return e.kind() == v1::DecoderEvent::TOKEN_ACCEPTED;
      });
  if (token_accepted || decoder.accepted_tokens_size() != accepted_tokens_) {
    last_token_ = captured;
  }
  accepted_tokens_ = decoder.accepted_tokens_size();
  diver_signing_ = token_held || (accepted_tokens_ > 0 &&
                                  captured - last_token_ <= signing_pause_);
  // Follow the diver followed before while the tracker keeps it; otherwise
  // the most confident one.
  const v1::DiverDetection* best = nullptr;
  for (const v1::DiverDetection& d : result.divers()) {
    if (d.object_class() == v1::DiverDetection::ROBOT || !IsFinite(d)) {
      continue;
    }
    if (d.confidence() < config_.servo().min_confidence()) continue;
    if (followed_track_ != 0 && d.track_id() == followed_track_) {
      best = &d;
      break;
    }
    if (best == nullptr || d.confidence() > best->confidence()) best = &d;
  }
  if (best == nullptr) {
    followed_.reset();
    servo_.Observe(captured, std::nullopt);
  } else {
    const v1::BoundingBox& b = best->normalized_box();
    followed_ = NormalizedBox{b.x_min(), b.y_min(), b.x_max(), b.y_max()};
    followed_track_ = best->track_id();
    servo_.Observe(captured, followed_);
  }
  if (result.has_instruction() &&
      result.instruction().instruction_id() > last_instruction_id_) {
    last_instruction_id_ = result.instruction().instruction_id();
    // A refused instruction is reported to the listener and changes
    // nothing; the robot goes on with what it did.
    executor_->Execute(result.instruction(), now).IgnoreError();
    SyncParameters();
  }
}

void Controller::OnSessionOpened(bool resumed) {
  if (!resumed) last_instruction_id_ = 0;
}

void Controller::SyncParameters() {
  servo_.set_target_size(parameters_.Get("target_size"));
  servo_.set_max_speed(parameters_.Get("max_speed"));
}

AquaCommand Controller::Wanted(absl::Time now) {
  AquaCommand want;
  switch (activity_.task) {
    case FOLLOW:
      want = servo_.Command(now);
      // Neither chase nor back away from a diver who is talking.
      if (diver_signing_ && config_.servo().hold_distance_while_signing()) {
        want.speed = 0;
      }
      break;
    case LEFT:
      want.yaw = -parameters_.Get("turn_command");
      break;
    case RIGHT:
      want.yaw = parameters_.Get("turn_command");
      break;
    case UP:
      want.heave = parameters_.Get("heave_command");
      break;
    case DOWN:
      want.heave = -parameters_.Get("heave_command");
      break;
    case FORWARD:
      want.speed = parameters_.Get("forward_command");
      break;
    default:  // HOVER: the autopilot holds the robot in place.
      break;
  }
  return want;
}

AquaCommand Controller::Tick(absl::Time now) {
  activity_ = executor_->At(now);
  AquaCommand out;
  watchdog_tripped_ = !last_result_ || now - *last_result_ > watchdog_;
  if (!watchdog_tripped_) {
    const AquaCommand want = Wanted(now);
    const double dt =
        last_tick_ ? std::max(0.0, absl::ToDoubleSeconds(now - *last_tick_))
                   : 0.0;
    const double step = config_.servo().max_command_rate() * dt;
    out.roll = Slew(last_command_.roll, want.roll, step);
    out.pitch = Slew(last_command_.pitch, want.pitch, step);
    out.yaw = Slew(last_command_.yaw, want.yaw, step);
    out.heave = Slew(last_command_.heave, want.heave, step);
    out.speed = Slew(last_command_.speed, want.speed, step);
  }
  // Tripped: hover at once, not slewed; the link or the server is gone.
  return Issue(out, now);
}

AquaCommand Controller::Stop(absl::Time now) {
  return Issue(AquaCommand{}, now);
}

AquaCommand Controller::Issue(AquaCommand command, absl::Time now) {
  command.time = now;
  command.sequence = ++sequence_;
  last_command_ = command;
  last_tick_ = now;
  return command;
}

}  // namespace diverlink::pilot
