// SPDX-License-Identifier: Apache-2.0
//
// Idle perception pipelines (a session's diver detector and gesture
// recognizer) kept for the next session that asks for the same ones.
// Building a pipeline copies and parses its models' weights and runs each
// network once: about 30 ms for the default pipelines, several times what
// analysing one image then costs. One-image analysis builds a session per
// call, so it takes its pipelines from here and gives them back.
//
// Pipelines are given back reset (no state of the last image survives) and
// are keyed by everything they were built from; at most `capacity` are
// kept, the least recently given back dropped first. Thread-safe.

#ifndef DIVERLINK_SERVER_PIPELINE_CACHE_H_
#define DIVERLINK_SERVER_PIPELINE_CACHE_H_

#include <cstddef>
#include <list>
#include <memory>
#include <optional>
#include <string>

#include "absl/base/thread_annotations.h"
#include "common/mutex.h"
#include "perception/diver_detector.h"
#include "perception/gesture_recognizer.h"
#include "perception/markers.h"

namespace diverlink::server {

// What a session runs on its frames; any part may be null.
struct Pipelines {
  std::unique_ptr<perception::DiverDetector> diver_detector;
  std::unique_ptr<perception::GestureRecognizer> gesture_recognizer;
  // The card reader inside gesture_recognizer (marker modes), for the
  // result's marker detections.
  const perception::MarkerGestureRecognizer* card_reader = nullptr;
};

class PipelineCache {
 public:
  explicit PipelineCache(size_t capacity) : capacity_(capacity) {}

  PipelineCache(const PipelineCache&) = delete;
  PipelineCache& operator=(const PipelineCache&) = delete;

  // Removes and returns pipelines given back under `key`, most recent
  // first; nothing when none are idle.
  std::optional<Pipelines> Take(const std::string& key);

  // Resets `pipelines` and keeps them under `key`, dropping the least
  // recently given back beyond capacity.
  void Give(std::string key, Pipelines pipelines);

  size_t idle() const;

 private:
  struct Entry {
    std::string key;
    Pipelines pipelines;
  };
  const size_t capacity_;
  mutable Mutex mu_;
  std::list<Entry> idle_ ABSL_GUARDED_BY(mu_);  // Most recent first.
};

}  // namespace diverlink::server

#endif  // DIVERLINK_SERVER_PIPELINE_CACHE_H_
