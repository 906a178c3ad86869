#include "server/http/metrics_text.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "absl/strings/str_cat.h"

namespace uwb::http {
namespace {

std::string Escape(const std::string& text, bool quote) {
  std::string out;
  for (const char c : text) {
    if (c == '\\') {
      out += "\\\\";
    } else if (c == '\n') {
      out += "\\n";
    } else if (c == '"' && quote) {
      out += "\\\"";
    } else {
      out += c;
    }
  }
  return out;
}

std::string Number(double v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "+Inf" : "-Inf";
  if (v == std::floor(v) && std::fabs(v) < 1e15) return absl::StrCat(static_cast<int64_t>(v));
  // The shortest text that reads back as the same double.
  char text[32];
  for (int precision = 6; precision <= 17; ++precision) {
    std::snprintf(text, sizeof text, "%.*g", precision, v);
    if (std::strtod(text, nullptr) == v) break;
  }
  return text;
}

}  // namespace

void MetricsText::Family(const std::string& name, const char* type, const std::string& help) {
  family_ = name;
  absl::StrAppend(&out_, "# HELP ", name, " ", Escape(help, false), "\n# TYPE ", name, " ", type,
                  "\n");
}

void MetricsText::Sample(const Labels& labels, double value) { Line(family_, labels, value); }

void MetricsText::Histogram(const Labels& labels, std::span<const double> bounds,
                            std::span<const int64_t> counts, double sum) {
  int64_t cumulative = 0;
  for (size_t k = 0; k < counts.size(); ++k) {
    cumulative += counts[k];
    Labels with_le = labels;
    with_le.emplace_back("le", k < bounds.size() ? Number(bounds[k]) : "+Inf");
    Line(family_ + "_bucket", with_le, static_cast<double>(cumulative));
  }
  Line(family_ + "_sum", labels, sum);
  Line(family_ + "_count", labels, static_cast<double>(cumulative));
}

void MetricsText::Line(const std::string& name, const Labels& labels, double value) {
  out_ += name;
  if (!labels.empty()) {
    out_ += '{';
    for (size_t k = 0; k < labels.size(); ++k) {
      absl::StrAppend(&out_, k == 0 ? "" : ",", labels[k].first, "=\"",
                      Escape(labels[k].second, true), "\"");
    }
    out_ += '}';
  }
  absl::StrAppend(&out_, " ", Number(value), "\n");
}

}  // namespace uwb::http
