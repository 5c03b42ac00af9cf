// SPDX-License-Identifier: Apache-2.0

#include "server/pipeline_cache.h"

#include <iterator>
#include <utility>

namespace diverlink::server {

std::optional<Pipelines> PipelineCache::Take(const std::string& key) {
  MutexLock lock(&mu_);
  for (auto it = idle_.begin(); it != idle_.end(); ++it) {
    if (it->key != key) continue;
    Pipelines taken = std::move(it->pipelines);
    idle_.erase(it);
    return taken;
  }
  return std::nullopt;
}

void PipelineCache::Give(std::string key, Pipelines pipelines) {
  if (capacity_ == 0) return;
  // Reset outside the lock: it may free a tracker's history.
  if (pipelines.diver_detector) pipelines.diver_detector->Reset();
  if (pipelines.gesture_recognizer) pipelines.gesture_recognizer->Reset();
  std::list<Entry> dropped;  // Freed after the lock is released.
  MutexLock lock(&mu_);
  idle_.push_front({std::move(key), std::move(pipelines)});
  while (idle_.size() > capacity_) {
    dropped.splice(dropped.begin(), idle_, std::prev(idle_.end()));
  }
}

size_t PipelineCache::idle() const {
  MutexLock lock(&mu_);
  return idle_.size();
}

}  // namespace diverlink::server
