// SPDX-License-Identifier: Apache-2.0

#include "server/metrics.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace diverlink::server {
namespace {

bool IsValidName(const std::string& name) {
  if (name.empty()) return false;
  for (size_t i = 0; i < name.size(); ++i) {
    const char c = name[i];
    const bool letter = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
                        c == '_' || c == ':';
    if (!letter && !(i > 0 && c >= '0' && c <= '9')) return false;
  }
  return true;
}

// A label value with backslash, quote and newline escaped, as the text
// format asks.
std::string EscapeLabelValue(const std::string& value) {
  std::string out;
  out.reserve(value.size());
  for (char c : value) {
    if (c == '\\' || c == '"') {
      out += '\\';
      out += c;
    } else if (c == '\n') {
      out += "\\n";
    } else {
      out += c;
    }
  }
  return out;
}

// "{a="x",b="y"}" with `extra` (e.g. le) last; "" for no labels.
std::string LabelText(const Labels& labels, const std::string& extra = "") {
  if (labels.empty() && extra.empty()) return "";
  std::string out = "{";
  for (const auto& [name, value] : labels) {
    if (out.size() > 1) out += ',';
    absl::StrAppend(&out, name, "=\"", EscapeLabelValue(value), "\"");
  }
  if (!extra.empty()) {
    if (out.size() > 1) out += ',';
    out += extra;
  }
  return out + "}";
}

// Shortest text that reads back as `value`; the format's spellings of the
// infinities and NaN.
std::string Number(double value) {
  if (std::isnan(value)) return "NaN";
  if (std::isinf(value)) return value > 0 ? "+Inf" : "-Inf";
  std::string text = absl::StrFormat("%.15g", value);
  if (std::strtod(text.c_str(), nullptr) != value) {
    text = absl::StrFormat("%.17g", value);
  }
  return text;
}

[[noreturn]] void Misuse(const std::string& what) {
  std::fprintf(stderr, "MetricsRegistry: %s\n", what.c_str());
  std::abort();
}

}  // namespace

Histogram::Histogram(std::vector<double> upper_bounds)
    : upper_bounds_(std::move(upper_bounds)),
      counts_(new std::atomic<uint64_t>[upper_bounds_.size() + 1]) {
  for (size_t i = 0; i + 1 < upper_bounds_.size(); ++i) {
    if (!(upper_bounds_[i] < upper_bounds_[i + 1])) {
      Misuse("histogram bounds must ascend");
    }
  }
  for (size_t i = 0; i <= upper_bounds_.size(); ++i) counts_[i] = 0;
}

void Histogram::Observe(double value) {
  size_t i = 0;
  while (i < upper_bounds_.size() && value > upper_bounds_[i]) ++i;
  counts_[i].fetch_add(1, std::memory_order_relaxed);
  sum_.fetch_add(value, std::memory_order_relaxed);
}

uint64_t Histogram::CumulativeCount(size_t i) const {
  uint64_t total = 0;
  for (size_t b = 0; b <= i && b <= upper_bounds_.size(); ++b) {
    total += counts_[b].load(std::memory_order_relaxed);
  }
  return total;
}

struct MetricsRegistry::Series {
  Labels labels;
  std::unique_ptr<Counter> counter;
  std::unique_ptr<Gauge> gauge;
  std::unique_ptr<Histogram> histogram;
  std::function<double()> read;  // Function series.
};

struct MetricsRegistry::Family {
  std::string name, help;
  Type type;
  std::vector<std::unique_ptr<Series>> series;
};

MetricsRegistry::MetricsRegistry() = default;
MetricsRegistry::~MetricsRegistry() = default;

MetricsRegistry::Series& MetricsRegistry::AddSeries(const std::string& name,
                                                    const std::string& help,
                                                    Type type,
                                                    const Labels& labels) {
  if (!IsValidName(name))
    Misuse(absl::StrCat("bad metric name \"", name, "\""));
  for (const auto& [label, value] : labels) {
    if (!IsValidName(label) || label == "le") {
      Misuse(absl::StrCat("bad label name \"", label, "\" on ", name));
    }
  }
  Family* family = nullptr;
  for (const auto& f : families_) {
    if (f->name == name) family = f.get();
  }
  if (family == nullptr) {
    families_.push_back(std::make_unique<Family>(Family{name, help, type, {}}));
    family = families_.back().get();
  } else if (family->type != type) {
    Misuse(absl::StrCat("metric ", name, " added with two types"));
  }
  for (const auto& s : family->series) {
    if (s->labels == labels) {
      Misuse(absl::StrCat("metric ", name, LabelText(labels), " added twice"));
    }
  }
  family->series.push_back(std::make_unique<Series>());
  family->series.back()->labels = labels;
  return *family->series.back();
}

Counter& MetricsRegistry::AddCounter(const std::string& name,
                                     const std::string& help,
                                     const Labels& labels) {
  MutexLock lock(&mu_);
  Series& s = AddSeries(name, help, Type::kCounter, labels);
  s.counter = std::make_unique<Counter>();
  return *s.counter;
}

Gauge& MetricsRegistry::AddGauge(const std::string& name,
                                 const std::string& help,
                                 const Labels& labels) {
  MutexLock lock(&mu_);
  Series& s = AddSeries(name, help, Type::kGauge, labels);
  s.gauge = std::make_unique<Gauge>();
  return *s.gauge;
}

Histogram& MetricsRegistry::AddHistogram(const std::string& name,
                                         const std::string& help,
                                         std::vector<double> upper_bounds,
                                         const Labels& labels) {
  MutexLock lock(&mu_);
  Series& s = AddSeries(name, help, Type::kHistogram, labels);
  s.histogram = std::make_unique<Histogram>(std::move(upper_bounds));
  return *s.histogram;
}

void MetricsRegistry::AddGaugeFunction(const std::string& name,
                                       const std::string& help,
                                       const Labels& labels,
                                       std::function<double()> read) {
  MutexLock lock(&mu_);
  AddSeries(name, help, Type::kGauge, labels).read = std::move(read);
}

void MetricsRegistry::AddCounterFunction(const std::string& name,
                                         const std::string& help,
                                         const Labels& labels,
                                         std::function<double()> read) {
  MutexLock lock(&mu_);
  AddSeries(name, help, Type::kCounter, labels).read = std::move(read);
}

std::string MetricsRegistry::Render() const {
  MutexLock lock(&mu_);
  std::string out;
  for (const auto& f : families_) {
    static constexpr const char* kTypeNames[] = {"counter", "gauge",
                                                 "histogram"};
    absl::StrAppend(&out, "# HELP ", f->name, " ", f->help, "\n# TYPE ",
                    f->name, " ", kTypeNames[static_cast<int>(f->type)], "\n");
    for (const auto& s : f->series) {
      if (s->histogram != nullptr) {
        const Histogram& h = *s->histogram;
        const size_t n = h.upper_bounds().size();
        for (size_t i = 0; i <= n; ++i) {
          const std::string le = absl::StrCat(
              "le=\"", i < n ? Number(h.upper_bounds()[i]) : "+Inf", "\"");
          absl::StrAppend(&out, f->name, "_bucket", LabelText(s->labels, le),
                          " ", h.CumulativeCount(i), "\n");
        }
        absl::StrAppend(&out, f->name, "_sum", LabelText(s->labels), " ",
                        Number(h.sum()), "\n", f->name, "_count",
                        LabelText(s->labels), " ", h.CumulativeCount(n), "\n");
        continue;
      }
      const double value = s->read      ? s->read()
                           : s->counter ? s->counter->value()
                                        : s->gauge->value();
      absl::StrAppend(&out, f->name, LabelText(s->labels), " ", Number(value),
                      "\n");
    }
  }
  return out;
}

std::vector<double> LatencyBuckets() {
  return {0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1,
          0.25,  0.5,    1,     2.5,  5,     10};
}

}  // namespace diverlink::server
