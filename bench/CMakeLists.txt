# SPDX-License-Identifier: Apache-2.0
# Google Benchmark measurements (no pass/fail thresholds): see README.md and
# ../docs/benchmarks.md.

# Frames the benchmarks share, rendered by the sim.
add_library(diverlink_bench_frames STATIC frames.cc)
target_link_libraries(diverlink_bench_frames PUBLIC diverlink_sim ${OpenCV_LIBS} PRIVATE diverlink_warnings)

# The instruction decoder alone. The observation stream comes from the
# client's scripted session so that it matches what the server benchmarks
# and the demo stream.
add_executable(decoder_bench decoder_bench.cc)
target_link_libraries(decoder_bench PRIVATE diverlink_fsm diverlink_client benchmark::benchmark
                      diverlink_warnings)

# The gRPC server in process, on loopback; its own main() starts the server.
add_executable(stream_bench stream_bench.cc)
target_link_libraries(stream_bench PRIVATE diverlink_server diverlink_client diverlink_api_proto
                      diverlink_bench_frames
                      benchmark::benchmark absl::strings absl::time Threads::Threads
                      diverlink_warnings)

# The sim renderer (single thread, like one worker of a data set run).
add_executable(sim_bench sim_bench.cc)
target_link_libraries(sim_bench PRIVATE diverlink_sim benchmark::benchmark diverlink_warnings)

# The MDPM diver tracker on rendered frames.
add_executable(mdpm_bench mdpm_bench.cc)
target_link_libraries(mdpm_bench PRIVATE diverlink_perception diverlink_eval diverlink_bench_frames benchmark::benchmark
                      diverlink_warnings)

# The Kalman box tracker, 1-3 detections per frame.
add_executable(box_tracker_bench box_tracker_bench.cc)
target_link_libraries(box_tracker_bench PRIVATE diverlink_perception benchmark::benchmark
                      diverlink_warnings)

# The ONNX diver detectors, JPEG decode included.
add_executable(detector_bench detector_bench.cc)
target_link_libraries(detector_bench PRIVATE diverlink_perception diverlink_bench_frames benchmark::benchmark
                      diverlink_warnings)

add_executable(gesture_bench gesture_bench.cc)
target_link_libraries(gesture_bench PRIVATE diverlink_perception diverlink_bench_frames benchmark::benchmark
                      diverlink_warnings)

# The pilot: encoding a camera frame, one controller tick.
add_executable(pilot_bench pilot_bench.cc)
target_link_libraries(pilot_bench PRIVATE diverlink_pilot diverlink_sim benchmark::benchmark
                      diverlink_warnings)

# A watcher's cost to the robot's stream, and its previews' encoding.
add_executable(watch_bench watch_bench.cc)
target_link_libraries(watch_bench PRIVATE diverlink_server diverlink_common benchmark::benchmark
                      diverlink_warnings)

# Reading marker cards.
add_executable(marker_bench marker_bench.cc)
target_link_libraries(marker_bench PRIVATE diverlink_perception benchmark::benchmark diverlink_warnings)

# What recording and rendering metrics cost.
add_executable(metrics_bench metrics_bench.cc)
target_link_libraries(metrics_bench PRIVATE diverlink_server diverlink_common benchmark::benchmark
                      diverlink_warnings)

# diverlink-bench load|soak: many sessions against a real diverlinkd it
# starts (tests/server_process.h), for the reliability figures.
if(TARGET diverlink_test_support)
  add_executable(diverlink-bench diverlink_bench.cc)
  target_compile_definitions(diverlink-bench PRIVATE DIVERLINK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_link_libraries(diverlink-bench PRIVATE diverlink_test_support diverlink_api_proto diverlink_common
                        diverlink_sim
                        gRPC::grpc++ ${OpenCV_LIBS} absl::flags absl::flags_parse absl::flags_usage
                        absl::strings absl::str_format absl::time Threads::Threads diverlink_warnings)
  add_dependencies(diverlink-bench diverlinkd)
endif()
