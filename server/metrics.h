// SPDX-License-Identifier: Apache-2.0
//
// Process metrics in Prometheus' text exposition format (version 0.0.4):
// counters, gauges and histograms, each a family of series that differ by
// label values fixed when the series is added. Recording is lock-free
// (atomics), so the hot path of a frame pays a few relaxed adds; rendering
// takes the registry's lock only to walk the families.
//
//   MetricsRegistry metrics;
//   Counter& frames = metrics.AddCounter("app_frames_total", "Frames.");
//   frames.Increment();
//   std::string page = metrics.Render();
//
// Thread-safe. Metrics live as long as their registry; the references that
// Add* returns stay valid.

#ifndef DIVERLINK_SERVER_METRICS_H_
#define DIVERLINK_SERVER_METRICS_H_

#include <atomic>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "common/mutex.h"

namespace diverlink::server {

// Label name/value pairs of one series, e.g. {{"stage", "decoder"}}.
using Labels = std::vector<std::pair<std::string, std::string>>;

class Counter {
 public:
  // `by` must not be negative: a counter only goes up.
  void Increment(double by = 1) {
    value_.fetch_add(by, std::memory_order_relaxed);
  }
  double value() const { return value_.load(std::memory_order_relaxed); }

 private:
  std::atomic<double> value_{0};
};

class Gauge {
 public:
  void Set(double value) { value_.store(value, std::memory_order_relaxed); }
  void Add(double by) { value_.fetch_add(by, std::memory_order_relaxed); }
  double value() const { return value_.load(std::memory_order_relaxed); }

 private:
  std::atomic<double> value_{0};
};

class Histogram {
 public:
  // `upper_bounds`: the buckets' inclusive upper bounds, ascending; +Inf is
  // implied.
  explicit Histogram(std::vector<double> upper_bounds);

  void Observe(double value);

  const std::vector<double>& upper_bounds() const { return upper_bounds_; }
  // Observations <= upper_bounds()[i] (cumulative); i == size(): all.
  uint64_t CumulativeCount(size_t i) const;
  double sum() const { return sum_.load(std::memory_order_relaxed); }

 private:
  const std::vector<double> upper_bounds_;
  // Per bucket (not cumulative), the last one for +Inf.
  std::unique_ptr<std::atomic<uint64_t>[]> counts_;
  std::atomic<double> sum_{0};
};

class MetricsRegistry {
 public:
  MetricsRegistry();
  ~MetricsRegistry();
  MetricsRegistry(const MetricsRegistry&) = delete;
  MetricsRegistry& operator=(const MetricsRegistry&) = delete;

  // A series of family `name` (created with `help` by its first series; a
  // family has one type). Names follow Prometheus' rules ([a-zA-Z_:]
  // [a-zA-Z0-9_:]*); a name or type clash is a programming error and
  // aborts.
  Counter& AddCounter(const std::string& name, const std::string& help,
                      const Labels& labels = {});
  Gauge& AddGauge(const std::string& name, const std::string& help,
                  const Labels& labels = {});
  Histogram& AddHistogram(const std::string& name, const std::string& help,
                          std::vector<double> upper_bounds,
                          const Labels& labels = {});
  // A gauge whose value `read` gives at each render (e.g. a count kept
  // elsewhere). `read` runs under the registry's lock: it must not call
  // back into the registry.
  void AddGaugeFunction(const std::string& name, const std::string& help,
                        const Labels& labels, std::function<double()> read);
  // The same for a counter kept elsewhere (e.g. the kernel's CPU time).
  void AddCounterFunction(const std::string& name, const std::string& help,
                          const Labels& labels, std::function<double()> read);

  // Every family, in the order they were added, in the text format.
  std::string Render() const;

 private:
  enum class Type { kCounter, kGauge, kHistogram };
  struct Series;
  struct Family;

  Series& AddSeries(const std::string& name, const std::string& help, Type type,
                    const Labels& labels) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  mutable Mutex mu_;
  std::vector<std::unique_ptr<Family>> families_ ABSL_GUARDED_BY(mu_);
};

// The buckets Prometheus' client libraries default to for latencies in
// seconds, from 5 ms to 10 s, with 1 and 2.5 ms added: a frame's stages
// take milliseconds.
std::vector<double> LatencyBuckets();

}  // namespace diverlink::server

#endif  // DIVERLINK_SERVER_METRICS_H_
