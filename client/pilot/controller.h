// SPDX-License-Identifier: Apache-2.0
//
// The pilot's brain, free of any transport: server results go in, one
// AquaCommand per control tick comes out. It follows the diver with the
// visual servo, runs the instructions (executor.h), applies PARAM changes,
// hovers at once when results stop coming (the watchdog) and limits how
// fast any control may change, so that switching task or re-acquiring the
// diver never jumps.
//
// Not thread-safe: the pilot's runner serialises OnResult and Tick.

#ifndef DIVERLINK_CLIENT_PILOT_CONTROLLER_H_
#define DIVERLINK_CLIENT_PILOT_CONTROLLER_H_

#include <map>
#include <memory>
#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "client/pilot/aqua_link.h"
#include "client/pilot/executor.h"
#include "client/pilot/pilot_config.pb.h"
#include "client/pilot/servo.h"
#include "diverlink/v1/diverlink.pb.h"

namespace diverlink::pilot {

class Controller {
 public:
  // INVALID_ARGUMENT naming the field for a config that does not validate.
  // `listener` (may be null) hears every instruction, activity change and
  // parameter change.
  static absl::StatusOr<std::unique_ptr<Controller>> Create(
      const PilotConfig& config, InstructionExecutor::Listener* listener);

  // A result from the server, received at `now`. A rejected frame's result
  // still shows the link is alive, but no diver and no instruction.
  void OnResult(const v1::FrameResult& result, absl::Time now);

  // The session was (re)opened. Instruction ids go on in a resumed
  // session, so one already executed is not run twice after a reconnect; a
  // new session numbers them afresh.
  void OnSessionOpened(bool resumed);

  // The link to the server dropped: no result will come until it is back,
  // so the next tick hovers at once instead of after the watchdog's wait.
  void OnLinkDropped();

  // One control tick: the command to send at `now` (times increase).
  AquaCommand Tick(absl::Time now);

  // The last command, sent when the pilot stops: hover, next in sequence.
  AquaCommand Stop(absl::Time now);

  const Activity& activity() const { return activity_; }
  const VisualServo& servo() const { return servo_; }
  // The box followed on the last result, if a diver was seen.
  const std::optional<NormalizedBox>& followed() const { return followed_; }
  // Whether the diver is signing: on the last result, the decoder held a
  // token it can take, or an instruction was half-signed and its last token
  // was accepted within servo.signing_pause.
  bool diver_signing() const { return diver_signing_; }
  // Whether the last tick was forced to hover by the watchdog.
  bool watchdog_tripped() const { return watchdog_tripped_; }
  const Parameters& parameters() const { return parameters_; }

 private:
  Controller(const PilotConfig& config, const ServoSettings& servo);
  AquaCommand Wanted(absl::Time now);
  // Stamps `command` with `now` and the next sequence number, as the last
  // command sent.
  AquaCommand Issue(AquaCommand command, absl::Time now);
  void SyncParameters();

  PilotConfig config_;
  absl::Duration watchdog_;
  absl::Duration signing_pause_;
  Parameters parameters_;
  VisualServo servo_;
  std::optional<InstructionExecutor> executor_;
  Activity activity_;
  std::optional<absl::Time> last_result_;
  std::optional<NormalizedBox> followed_;
  uint32_t followed_track_ = 0;
  uint64_t last_instruction_id_ = 0;
  std::optional<absl::Time> last_tick_;
  AquaCommand last_command_;
  bool watchdog_tripped_ = false;
  bool diver_signing_ = false;
  // The half-signed instruction's token count on the last result, and when
  // it last changed.
  int accepted_tokens_ = 0;
  absl::Time last_token_ = absl::InfinitePast();
  uint64_t sequence_ = 0;
};

// The pilot's settings that PARAM may bind, with their values in `config`.
std::map<std::string, double> TunableSettings(const PilotConfig& config);

// The servo settings `config` describes.
ServoSettings ServoSettingsFrom(const PilotConfig& config);

}  // namespace diverlink::pilot

#endif  // DIVERLINK_CLIENT_PILOT_CONTROLLER_H_
