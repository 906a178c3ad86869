// Reference truth for a calibration: the known distance of each measured pair, from a jig
// (`jig:<metres>`: every pair at one distance), surveyed device positions (`surveyed`: the
// caller supplies id -> position), or explicit pairs (`pairs:<file.csv>`, columns
// a,b,distance_m). Sources may be mixed; the most specific wins: pairs > surveyed > jig.
// Immutable once built; safe to share between threads for reading.
#pragma once

#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace uwb::calibration {

using DevicePositions = std::map<std::string, Eigen::Vector3d>;

class Reference {
 public:
  Reference() = default;

  // Parses a comma-separated spec, e.g. "jig:2", "surveyed", "surveyed,pairs:extra.csv".
  // `positions` serve `surveyed` (required non-empty then). `pairs:<file>` is refused: the
  // engine reads no files (the caller reads one and calls AddPairsCsv). INVALID_ARGUMENT names
  // the offending part.
  static absl::StatusOr<Reference> Parse(const std::string& spec,
                                         const DevicePositions& positions = {});

  void SetJig(double distance_m) { jig_m_ = distance_m; }
  void SetSurveyed(DevicePositions positions) { positions_ = std::move(positions); }
  // Overrides any earlier distance of the unordered pair.
  void SetPair(const std::string& a, const std::string& b, double distance_m);
  // CSV text (RFC 4180 quoting, server/core/csv.h) with a header naming a, b, distance_m (any
  // order, other columns ignored).
  // `source` names the text in errors: "<source> line N: <column> = '<value>' ...".
  absl::Status AddPairsCsv(const std::string& text, const std::string& source);

  // The reference distance of a pair (order irrelevant), or nullopt when no source knows it.
  std::optional<double> DistanceM(const std::string& a, const std::string& b) const;

  bool empty() const { return !jig_m_ && positions_.empty() && pairs_.empty(); }
  // The explicit pairs, keyed by the ids in lexical order (e.g. to send them to a server).
  const std::map<std::pair<std::string, std::string>, double>& pairs() const { return pairs_; }
  // E.g. "jig 2 m + 12 surveyed positions + 3 explicit pairs".
  std::string Describe() const;

 private:
  static std::pair<std::string, std::string> Key(const std::string& a, const std::string& b) {
    return a < b ? std::make_pair(a, b) : std::make_pair(b, a);
  }

  std::optional<double> jig_m_;
  DevicePositions positions_;
  std::map<std::pair<std::string, std::string>, double> pairs_;
};

}  // namespace uwb::calibration
