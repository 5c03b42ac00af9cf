// SPDX-License-Identifier: Apache-2.0
//
// diverlink-pilot: the robot's onboard client. Streams the camera to
// diverlinkd, follows the diver with the visual servo, executes the
// diver's instructions and commands the robot at the control rate.
//
//   diverlink-pilot [--config=FILE] [--server=HOST:PORT] [--camera=SOURCE]
//                   [--link=TARGET] [--session_id=ID] [--log=FILE]
//                   [--results=FILE]
//   diverlink-pilot --link=sim --report_dir=DIR
//                   --camera=sim:config/scenarios/follow-s-curve.textproto
//   (the last: a closed-loop run over the sim)
//
// Settings: the embedded config/pilot.textproto, then --config, then flags.

#include <csignal>
#include <cstdio>
#include <memory>
#include <string>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "client/connection_flags.h"
#include "client/frame_source.h"
#include "client/pilot/closed_loop.h"
#include "client/pilot/config.h"
#include "client/pilot/controller.h"
#include "client/pilot/pilot.h"
#include "client/pilot/session_link.h"
#include "client/pilot/sim_world.h"
#include "client/pilot/udp_aqua_link.h"
#include "client/results_log.h"
#include "common/clock.h"
#include "common/json.h"
#include "common/proto_time.h"
#include "grpcpp/grpcpp.h"
#ifdef DIVERLINK_HAVE_ROS
#include "client/pilot/ros_aqua_link.h"
#endif

ABSL_FLAG(std::string, config, "", "Pilot config file (pilot_config.proto).");
ABSL_FLAG(std::string, server, "", "diverlinkd address; overrides the config.");
ABSL_FLAG(std::string, camera, "",
          "device:N, file:PATH, dir:PATH or sim:SCENARIO; overrides the "
          "config.");
ABSL_FLAG(std::string, link, "",
          "sim, none (a dry run: commands go nowhere), udp:HOST:PORT or "
          "ros:TOPIC; overrides the config.");
ABSL_FLAG(std::string, session_id, "", "Session id; overrides the config.");
ABSL_FLAG(std::string, log, "", "JSON-lines log file; overrides the config.");
ABSL_FLAG(std::string, report_dir, "",
          "sim: cameras only: where to write the closed-loop plots.");
ABSL_FLAG(double, follow_until_s, 0,
          "sim: cameras only: frames before this time count towards the "
          "framing figures (0: until the diver stops to sign, or all).");
ABSL_FLAG(bool, quiet, false, "Log to the file only, not standard error.");
ABSL_FLAG(std::string, results, "",
          "Write every result as a JSON line to this file (replaced), as "
          "diverlink-batch does: client/results_log.h.");

namespace diverlink::pilot {
namespace {

std::atomic<bool> stop_requested{false};

void OnSignal(int) { stop_requested.store(true); }

absl::StatusOr<std::unique_ptr<AquaLink>> OpenLink(const std::string& target) {
  if (target == "none") return std::unique_ptr<AquaLink>(new NoRobotLink());
  if (absl::StartsWith(target, "udp:")) {
    auto link = UdpAquaLink::Create(target.substr(4));
    if (!link.ok()) return link.status();
    return std::unique_ptr<AquaLink>(std::move(*link));
  }
  if (absl::StartsWith(target, "ros:")) {
#ifdef DIVERLINK_HAVE_ROS
    auto link = RosAquaLink::Create(target.substr(4), "diverlink_pilot");
    if (!link.ok()) return link.status();
    return std::unique_ptr<AquaLink>(std::move(*link));
#else
    return absl::UnimplementedError(
        "this diverlink-pilot was built without ROS (-DDIVERLINK_WITH_ROS=ON)");
#endif
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "link \"", target, "\": expected none, udp:HOST:PORT or ros:TOPIC"));
}

absl::Status Run() {
  absl::StatusOr<PilotConfig> loaded =
      absl::GetFlag(FLAGS_config).empty()
          ? absl::StatusOr<PilotConfig>(DefaultPilotConfig())
          : LoadPilotConfig(absl::GetFlag(FLAGS_config));
  if (!loaded.ok()) return loaded.status();
  PilotConfig config = std::move(*loaded);
  if (!absl::GetFlag(FLAGS_server).empty())
    config.mutable_server()->set_address(absl::GetFlag(FLAGS_server));
  if (!absl::GetFlag(FLAGS_camera).empty())
    config.mutable_camera()->set_source(absl::GetFlag(FLAGS_camera));
  if (!absl::GetFlag(FLAGS_link).empty())
    config.mutable_link()->set_target(absl::GetFlag(FLAGS_link));
  if (!absl::GetFlag(FLAGS_session_id).empty())
    config.mutable_server()->set_session_id(absl::GetFlag(FLAGS_session_id));
  if (!absl::GetFlag(FLAGS_log).empty())
    config.set_log_path(absl::GetFlag(FLAGS_log));
  if (absl::Status s = ValidatePilotConfig(config); !s.ok()) return s;

  auto log = PilotLog::Open(config.log_path(), absl::GetFlag(FLAGS_quiet));
  if (!log.ok()) return log.status();
  std::unique_ptr<client::ResultsLog> results;
  if (const std::string path = absl::GetFlag(FLAGS_results); !path.empty()) {
    auto created = client::ResultsLog::Create(path);
    if (!created.ok()) return created.status();
    results = std::move(*created);
  }
  auto controller = Controller::Create(config, log->get());
  if (!controller.ok()) return controller.status();

  ReconnectPolicy policy;
  policy.initial = FromProto(config.server().reconnect_initial());
  policy.max = FromProto(config.server().reconnect_max());
  policy.result_timeout = FromProto(config.server().result_timeout());
  PilotLog& events = **log;
  Controller& brain = **controller;
  auto channel = client::OpenChannel(
      client::WithConnectionFlags(ConnectionFor(config.server())),
      ChannelArgumentsFor(policy));
  if (!channel.ok()) return channel.status();
  // Guards the controller: the control thread ticks it while the capture
  // thread feeds it results and these callbacks tell it of the link.
  Mutex brain_mu;
  SessionLink session(
      *channel, OpenRequestFor(config), policy,
      [&events, &brain, &brain_mu](const v1::SessionOpened& opened) {
        {
          MutexLock lock(&brain_mu);
          brain.OnSessionOpened(opened.resumed());
        }
        events.Event(
            MonotonicNow(), "session_opened",
            absl::StrCat(
                "\"session\":", JsonString(opened.session().session_id()),
                ",\"resumed\":", opened.resumed() ? "true" : "false"));
      },
      [&events, &brain, &brain_mu](const absl::Status& why) {
        {
          MutexLock lock(&brain_mu);
          brain.OnLinkDropped();
        }
        events.Failure(MonotonicNow(), "link_dropped", why);
      },
      [&events](const absl::Status& why) {
        events.Failure(MonotonicNow(), "connect_failed", why);
      });

  const std::string& source = config.camera().source();
  if (absl::StartsWith(source, "sim:")) {
    absl::StatusOr<sim::Scenario> scenario =
        sim::Simulation::LoadScenario(source.substr(4));
    if (!scenario.ok()) return scenario.status();
    auto world = SimWorld::Create(*scenario, sim::AquaDynamics{}, absl::Now());
    if (!world.ok()) return world.status();
    ClosedLoopOptions options;
    options.follow_until_s = absl::GetFlag(FLAGS_follow_until_s);
    options.results = results.get();
    options.recording = source;
    for (const sim::Swimmer& s : scenario->swimmer()) {
      if (options.follow_until_s == 0 && s.has_signs()) {
        options.follow_until_s = s.signs().after_s();
      }
    }
    auto report =
        RunClosedLoop(config, options, **world, session, brain, log->get());
    if (!report.ok()) return report.status();
    std::printf("%s\n", ClosedLoopSummary(*report).c_str());
    if (!absl::GetFlag(FLAGS_report_dir).empty()) {
      return WriteClosedLoopPlots(*report, config.servo().target_size(),
                                  absl::GetFlag(FLAGS_report_dir));
    }
    return absl::OkStatus();
  }

  auto frames = client::OpenFrameSource(source, config.camera().fps());
  if (!frames.ok()) return frames.status();
  auto link = OpenLink(config.link().target());
  if (!link.ok()) return link.status();
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  auto summary = RunLive(config, **frames, session, brain, brain_mu, **link,
                         events, results.get(), stop_requested);
  if (!summary.ok()) return summary.status();
  std::printf("%s\n", LiveSummaryText(*summary).c_str());
  return absl::OkStatus();
}

}  // namespace
}  // namespace diverlink::pilot

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "The robot's onboard client: streams the camera to diverlinkd, "
      "follows the diver and executes the diver's instructions.");
  absl::ParseCommandLine(argc, argv);
  const absl::Status status = diverlink::pilot::Run();
  if (!status.ok()) {
    std::fprintf(stderr, "diverlink-pilot: %s\n", status.ToString().c_str());
    return 1;
  }
  return 0;
}
