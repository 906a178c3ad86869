// Reference truth for a calibration: the known distance of each measured pair, from a jig (every
// pair at one distance), surveyed device positions (the caller supplies id -> position), or
// explicit pairs. Sources may be mixed; the most specific wins: pairs > surveyed > jig.
// ReferenceSources is what a request asks for (the API's Reference message); the `--reference`
// text (`jig:2,surveyed,pairs:FILE.csv`) and the pairs CSV are parsed here, once, for uwbctl and
// the tools; the engine reads no files (the caller's ReadFileFn does). Reference is the resolved
// lookup. Pure; a built Reference is safe to share between threads for reading.
#pragma once

#include <functional>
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

inline constexpr double kMaxReferenceDistanceM = 1000;  // the ranging limit of ds_twr.h

struct PairDistance {
  std::string a, b;
  double distance_m = 0;
  friend bool operator==(const PairDistance&, const PairDistance&) = default;
};

struct ReferenceSources {
  std::optional<double> jig_distance_m;  // every pair at this distance
  bool surveyed = false;                 // distances between the registered positions
  std::vector<PairDistance> pairs;       // explicit distances
  bool empty() const { return !jig_distance_m && !surveyed && pairs.empty(); }
  friend bool operator==(const ReferenceSources&, const ReferenceSources&) = default;
};

// INVALID_ARGUMENT naming the field, the value and what is accepted: no source at all; a jig or
// pair distance that is not in (0, kMaxReferenceDistanceM]; a pair whose ids are not device ids
// or are the same; one pair given twice with different distances.
absl::Status ValidateReferenceSources(const ReferenceSources& sources);

// E.g. "jig 2 m + surveyed + 3 explicit pairs".
std::string DescribeSources(const ReferenceSources& sources);

// Reads a file's bytes for the parser (the caller's I/O).
using ReadFileFn = std::function<absl::StatusOr<std::string>(const std::string& path)>;

// The `--reference` text: comma-separated `jig:<metres>` (a plain decimal number: no hex,
// exponents or units), `surveyed` and `pairs:<file.csv>` (read with `read_file`; refused when it
// is null), each of jig and surveyed at most once, no empty parts. INVALID_ARGUMENT names the
// part; a read_file error passes through. The result is validated.
absl::StatusOr<ReferenceSources> ParseReferenceSpec(const std::string& spec,
                                                    const ReadFileFn& read_file = nullptr);

// Pairs CSV text (RFC 4180 quoting, server/core/csv.h) with a header naming a, b, distance_m (any
// order, other columns ignored; blank lines and # comments skipped). `source` names the text in
// errors: "<source> line N: <column> = '<value>' ...". A pair repeated with the same distance
// counts once.
absl::StatusOr<std::vector<PairDistance>> ParsePairsCsv(const std::string& text,
                                                        const std::string& source);

class Reference {
 public:
  Reference() = default;

  // The sources resolved: `positions` serve `surveyed` (INVALID_ARGUMENT when it is asked for
  // and `positions` is empty). The sources are validated first.
  static absl::StatusOr<Reference> From(const ReferenceSources& sources,
                                        const DevicePositions& positions = {});
  // ParseReferenceSpec (no files) then From: for tools and tests, e.g. Parse("jig:2").
  static absl::StatusOr<Reference> Parse(const std::string& spec,
                                         const DevicePositions& positions = {});

  void SetJig(double distance_m) { jig_m_ = distance_m; }
  void SetSurveyed(DevicePositions positions) { positions_ = std::move(positions); }
  // Overrides any earlier distance of the unordered pair.
  void SetPair(const std::string& a, const std::string& b, double distance_m);
  // ParsePairsCsv, then SetPair for each.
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
