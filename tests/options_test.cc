// SPDX-License-Identifier: Apache-2.0
//
// Server settings: the shipped example config equals the built-in defaults,
// a config file overrides only what it sets, and bad values are named.

#include "server/options.h"

#include <fstream>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/server_process.h"

namespace diverlink::server {
namespace {

using ::testing::HasSubstr;

std::string ConfigFile(const std::string& text) {
  const std::string path = diverlink::testing::MakeTempDir() + "/c.textproto";
  std::ofstream(path) << text;
  return path;
}

TEST(OptionsTest, ShippedExampleConfigHoldsTheBuiltInDefaults) {
  ServerOptions from_file;
  ASSERT_TRUE(ApplyConfigFile(std::string(DIVERLINK_SOURCE_DIR) +
                                  "/config/diverlinkd.textproto",
                              from_file)
                  .ok());
  const ServerOptions defaults;
  EXPECT_EQ(from_file.listen, defaults.listen);
  EXPECT_EQ(from_file.default_grammar, defaults.default_grammar);
  EXPECT_EQ(from_file.hold_frames, defaults.hold_frames);
  EXPECT_EQ(from_file.abandon_timeout, defaults.abandon_timeout);
  EXPECT_EQ(from_file.max_sessions, defaults.max_sessions);
  EXPECT_EQ(from_file.session_ttl, defaults.session_ttl);
  EXPECT_EQ(from_file.max_sessions_per_identity,
            defaults.max_sessions_per_identity);
  EXPECT_EQ(from_file.max_frame_bytes, defaults.max_frame_bytes);
  EXPECT_EQ(from_file.max_image_width, defaults.max_image_width);
  EXPECT_EQ(from_file.max_image_height, defaults.max_image_height);
  EXPECT_EQ(from_file.max_watchers_per_session,
            defaults.max_watchers_per_session);
  EXPECT_EQ(from_file.watch_queue_size, defaults.watch_queue_size);
  EXPECT_EQ(from_file.frame_queue_size, defaults.frame_queue_size);
  EXPECT_EQ(from_file.max_preview_side, defaults.max_preview_side);
  EXPECT_EQ(from_file.max_preview_fps, defaults.max_preview_fps);
  EXPECT_EQ(from_file.shutdown_grace, defaults.shutdown_grace);
  EXPECT_EQ(from_file.keepalive_time, defaults.keepalive_time);
  EXPECT_EQ(from_file.keepalive_timeout, defaults.keepalive_timeout);
  EXPECT_EQ(from_file.diver_model, defaults.diver_model);
  EXPECT_EQ(from_file.perception_threads, defaults.perception_threads);
  EXPECT_EQ(from_file.analysis_slots, defaults.analysis_slots);
  EXPECT_EQ(from_file.gesture_model, defaults.gesture_model);
  EXPECT_EQ(from_file.hand_colours, defaults.hand_colours);
  EXPECT_EQ(from_file.gesture_detector, defaults.gesture_detector);
  EXPECT_EQ(from_file.gesture_vote_frames, defaults.gesture_vote_frames);
  EXPECT_EQ(from_file.metrics_listen, defaults.metrics_listen);
  EXPECT_EQ(from_file.log_format, defaults.log_format);
  EXPECT_EQ(from_file.marker_deck, defaults.marker_deck);
  const perception::BoxTrackerParams& tracker = from_file.box_tracker;
  EXPECT_EQ(tracker.process_noise, defaults.box_tracker.process_noise);
  EXPECT_EQ(tracker.measurement_noise, defaults.box_tracker.measurement_noise);
  EXPECT_EQ(tracker.initial_velocity_noise,
            defaults.box_tracker.initial_velocity_noise);
  EXPECT_EQ(tracker.iou_gate, defaults.box_tracker.iou_gate);
  EXPECT_EQ(tracker.max_coast, defaults.box_tracker.max_coast);
  EXPECT_EQ(tracker.min_hits, defaults.box_tracker.min_hits);
  EXPECT_EQ(tracker.min_start_confidence,
            defaults.box_tracker.min_start_confidence);
  EXPECT_EQ(tracker.max_tracks, defaults.box_tracker.max_tracks);
  EXPECT_TRUE(from_file.grammars.empty());
}

TEST(OptionsTest, ConfigOverridesOnlyWhatItSetsAndResolvesGrammarPaths) {
  const std::string path = ConfigFile(
      "hold_frames: 2\ngesture_vote_frames: 3\n"
      "grammar { name: \"lab\" path: \"lab.textproto\" }\n");
  ServerOptions options;
  options.max_sessions = 7;
  ASSERT_TRUE(ApplyConfigFile(path, options).ok());
  EXPECT_EQ(options.hold_frames, 2);
  EXPECT_EQ(options.gesture_vote_frames, 3);
  EXPECT_EQ(options.max_sessions, 7);
  ASSERT_EQ(options.grammars.size(), 1u);
  EXPECT_EQ(options.grammars[0].name, "lab");
  EXPECT_EQ(options.grammars[0].path,
            path.substr(0, path.rfind('/')) + "/lab.textproto");
}

TEST(OptionsTest, TheBoxTrackerTakesWhatTheFileSetsAndKeepsTheRest) {
  ServerOptions options;
  ASSERT_TRUE(ApplyConfigFile(ConfigFile("box_tracker {\n"
                                         "  measurement_noise: 0.1\n"
                                         "  max_coast { seconds: 2 }\n"
                                         "  min_hits: 2\n"
                                         "}\n"),
                              options)
                  .ok());
  const perception::BoxTrackerParams defaults;
  EXPECT_EQ(options.box_tracker.measurement_noise, 0.1f);
  EXPECT_EQ(options.box_tracker.max_coast, absl::Seconds(2));
  EXPECT_EQ(options.box_tracker.min_hits, 2);
  EXPECT_EQ(options.box_tracker.process_noise, defaults.process_noise);
  EXPECT_EQ(options.box_tracker.iou_gate, defaults.iou_gate);
  EXPECT_EQ(options.box_tracker.max_tracks, defaults.max_tracks);
}

TEST(OptionsTest, ModelPathsAreRelativeToTheConfigFile) {
  const std::string path = ConfigFile(
      "gesture_detector: \"gd/model.textproto\"\n"
      "diver_model: \"/abs/model.textproto\"\n");
  ServerOptions options;
  ASSERT_TRUE(ApplyConfigFile(path, options).ok());
  EXPECT_EQ(options.gesture_detector,
            path.substr(0, path.rfind('/')) + "/gd/model.textproto");
  EXPECT_EQ(options.diver_model, "/abs/model.textproto");
}

TEST(OptionsTest, BadValuesAreNamedWithTheFile) {
  ServerOptions options;
  absl::Status s = ApplyConfigFile(ConfigFile("hold_frames: 0\n"), options);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()),
              HasSubstr("c.textproto: setting hold_frames"));

  // The failed file changed nothing.
  EXPECT_EQ(options.hold_frames, ServerOptions().hold_frames);

  s = ApplyConfigFile(ConfigFile("grammar { name: \"x\" }\n"), options);
  EXPECT_THAT(std::string(s.message()), HasSubstr("needs a name and a path"));

  s = ApplyConfigFile(ConfigFile("session_ttl { seconds: -1 }\n"), options);
  EXPECT_THAT(std::string(s.message()), HasSubstr("session_ttl"));

  s = ApplyConfigFile(ConfigFile("max_preview_side: 8\n"), options);
  EXPECT_THAT(std::string(s.message()), HasSubstr("max_preview_side"));
  s = ApplyConfigFile(ConfigFile("max_preview_fps: 0\n"), options);
  EXPECT_THAT(std::string(s.message()), HasSubstr("max_preview_fps"));
  s = ApplyConfigFile(ConfigFile("analysis_slots: 257\n"), options);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()),
              HasSubstr("analysis_slots: must be 0 (one per core) to 256"));
  EXPECT_EQ(options.analysis_slots, ServerOptions().analysis_slots);

  s = ApplyConfigFile(ConfigFile("hand_colours: \"skin-martian\"\n"), options);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()),
              HasSubstr("setting hand_colours: unknown hand colour preset "
                        "\"skin-martian\""));
  EXPECT_EQ(options.hand_colours, ServerOptions().hand_colours);

  s = ApplyConfigFile(ConfigFile("gesture_vote_frames: 31\n"), options);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()),
              HasSubstr("setting gesture_vote_frames: must be 0 (each "
                        "recognizer's own) to 30"));
  EXPECT_EQ(options.gesture_vote_frames, ServerOptions().gesture_vote_frames);

  s = ApplyConfigFile(ConfigFile("box_tracker { iou_gate: 1 }\n"), options);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()),
              HasSubstr("c.textproto: setting box_tracker: iou_gate must be "
                        "in [0, 1)"));
  EXPECT_EQ(options.box_tracker.iou_gate, ServerOptions().box_tracker.iou_gate);
  s = ApplyConfigFile(ConfigFile("box_tracker { min_hits: 0 }\n"), options);
  EXPECT_THAT(std::string(s.message()),
              HasSubstr("setting box_tracker: min_hits must be 1-100"));

  s = ApplyConfigFile(ConfigFile("keepalive_time { seconds: 0 }\n"), options);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()),
              HasSubstr("setting keepalive_time: must be in [1 ms, 24 h], "
                        "got 0"));
  EXPECT_EQ(options.keepalive_time, ServerOptions().keepalive_time);
  s = ApplyConfigFile(ConfigFile("keepalive_timeout { seconds: 100000 }\n"),
                      options);
  EXPECT_THAT(std::string(s.message()),
              HasSubstr("setting keepalive_timeout: must be in [1 ms, 24 h], "
                        "got 27h46m40s"));

  EXPECT_EQ(ApplyConfigFile("/nonexistent.textproto", options).code(),
            absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace diverlink::server
