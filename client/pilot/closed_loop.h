// SPDX-License-Identifier: Apache-2.0
//
// A closed-loop run in sim time: the sim renders what the simulated Aqua's
// camera sees, the pilot streams it to a real diverlinkd, and the
// controller's commands, ticked at the control rate, move the robot. The
// report says how well the robot kept the diver framed (from the sim's
// ground truth, not the detector's boxes), what instructions it took and
// for how long it hovered; plots of errors and commands go to PNG.

#ifndef DIVERLINK_CLIENT_PILOT_CLOSED_LOOP_H_
#define DIVERLINK_CLIENT_PILOT_CLOSED_LOOP_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "client/pilot/controller.h"
#include "client/pilot/pilot.h"
#include "client/pilot/session_link.h"
#include "client/pilot/sim_world.h"
#include "client/results_log.h"

namespace diverlink::pilot {

struct ClosedLoopOptions {
  // A result reaches the controller this long after its frame's capture
  // (the server's work and the network, as on the robot).
  absl::Duration latency = absl::Milliseconds(100);
  // Frames before this time count towards the framing figures (the
  // following phase); 0: all frames.
  double follow_until_s = 0;
  // Where each result goes as it comes back, under `recording` (the camera
  // source); null: nowhere.
  client::ResultsLog* results = nullptr;
  std::string recording;
};

// One control tick.
struct TickRecord {
  double time_s;
  AquaCommand command;
  Task task;
  uint64_t instruction_id;  // The activity's; 0: the default task.
};

// One camera frame.
struct FrameRecord {
  double time_s;
  // Ground truth: some of the diver in the frame, and not hidden by the
  // water (at least a tenth of its light reaches the camera).
  bool diver_visible;
  double true_horizontal, true_vertical, true_size;  // servo.h's errors.
  double true_width, true_height;                    // Of the box, normalised.
  bool detected;                      // The server reported the diver followed.
  double horizontal, vertical, size;  // From the detection.
  double robot_x, robot_y, robot_z;
};

struct ClosedLoopReport {
  int frames = 0;
  int follow_frames = 0;
  // Share of the following phase's frames with the diver in view and its
  // (true) box centre in the central third of the frame, both ways, and
  // with its apparent size within +-30 % of the target.
  double centred_share = 0;
  double size_share = 0;
  // Centred and at least half the target size: the robot kept up (a diver
  // left far behind can stay centred, shrinking, in clear water).
  double kept_up_share = 0;
  double detected_share = 0;  // Frames where the server saw the diver.
  // The server's mean time per frame (its timings.total), milliseconds.
  double mean_server_ms = 0;
  std::vector<v1::Instruction> instructions;
  // The first instruction's hover: when it began (sim seconds; -1: never)
  // and how long it lasted, and how far the robot drifted meanwhile.
  double hover_start_s = -1;
  double hover_s = 0;
  double hover_drift_m = 0;
  std::vector<TickRecord> ticks;
  std::vector<FrameRecord> records;
};

// Runs every frame of `world`'s scenario. The session must be open on a
// server (SessionLink reconnects as on the robot). UNAVAILABLE when the
// server cannot be reached at all.
absl::StatusOr<ClosedLoopReport> RunClosedLoop(const PilotConfig& config,
                                               const ClosedLoopOptions& options,
                                               SimWorld& world,
                                               SessionLink& session,
                                               Controller& controller,
                                               PilotLog* log);

// Writes errors.png (horizontal, vertical and size errors over time, true
// and detected), commands.png (yaw, pitch, heave and speed), and the
// records as frames.csv and ticks.csv into `dir`.
absl::Status WriteClosedLoopPlots(const ClosedLoopReport& report,
                                  double target_size, const std::string& dir);

// The report's figures as one line of text.
std::string ClosedLoopSummary(const ClosedLoopReport& report);

}  // namespace diverlink::pilot

#endif  // DIVERLINK_CLIENT_PILOT_CLOSED_LOOP_H_
