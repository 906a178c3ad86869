#include "storage/positions.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "server/core/status_macros.h"
#include "storage/internal/context.h"

namespace uwb::storage {
namespace {

using internal::Connection;
using internal::Statement;
using internal::WriteContext;

constexpr char kColumns[] =
    "SELECT time_ns, x_m, y_m, z_m, anchors_used, residual_rms_m, dop, calibration_id, quality, "
    "excluded_anchors, quality_reasons, horizontal_sigma_m, vertical_sigma_m, tracked_state, "
    "tracked_x_m, tracked_y_m, tracked_z_m, tracked_vx_mps, tracked_vy_mps, tracked_vz_mps, "
    "tracked_horizontal_sigma_m, tracked_vertical_sigma_m, tracked_ranges_used, "
    "tracked_gated_anchors, id "
    "FROM positions ";
constexpr int kIdColumn = 24;

// The schema's names of TrackedPosition::State (tracked_state's CHECK).
const char* StateName(TrackedPosition::State state) {
  switch (state) {
    case TrackedPosition::State::kUpdated:
      return "updated";
    case TrackedPosition::State::kRestarted:
      return "restarted";
    case TrackedPosition::State::kPredicted:
      return "predicted";
  }
  return "updated";
}

TrackedPosition::State StateOf(const std::string& name) {
  if (name == "restarted") return TrackedPosition::State::kRestarted;
  if (name == "predicted") return TrackedPosition::State::kPredicted;
  return TrackedPosition::State::kUpdated;
}

std::vector<std::string> IdList(const Statement& row, int column) {
  if (row.IsNull(column) || row.Text(column).empty()) return {};
  return absl::StrSplit(row.Text(column), ',');
}

PositionFix ReadFix(const Statement& row, const std::string& tag) {
  PositionFix fix;
  fix.tag = tag;
  fix.time_ns = row.Int(0);
  fix.x_m = row.Double(1);
  fix.y_m = row.Double(2);
  fix.z_m = row.Double(3);
  fix.anchors_used = static_cast<int32_t>(row.Int(4));
  constexpr double kUnknown = std::numeric_limits<double>::quiet_NaN();
  fix.residual_rms_m = row.IsNull(5) ? kUnknown : row.Double(5);
  fix.dop = row.IsNull(6) ? kUnknown : row.Double(6);
  fix.calibration_id = row.OptionalInt(7);
  if (!row.IsNull(8)) fix.quality = row.Text(8);
  fix.excluded_anchors = IdList(row, 9);
  if (!row.IsNull(10)) fix.quality_reasons = row.Text(10);
  fix.horizontal_sigma_m = row.IsNull(11) ? kUnknown : row.Double(11);
  fix.vertical_sigma_m = row.IsNull(12) ? kUnknown : row.Double(12);
  if (!row.IsNull(13)) {
    TrackedPosition& t = fix.tracked.emplace();
    t.state = StateOf(row.Text(13));
    t.x_m = row.Double(14);
    t.y_m = row.Double(15);
    t.z_m = row.Double(16);
    t.vx_mps = row.Double(17);
    t.vy_mps = row.Double(18);
    t.vz_mps = row.Double(19);
    t.horizontal_sigma_m = row.Double(20);
    t.vertical_sigma_m = row.Double(21);
    t.ranges_used = static_cast<int32_t>(row.Int(22));
    t.gated_anchors = IdList(row, 23);
  }
  return fix;
}

absl::Status ValidateFix(size_t index, const PositionFix& f) {
  auto bad = [&](const std::string& field, double value, const std::string& expected) {
    return absl::InvalidArgumentError(absl::StrCat("position ", index, " (tag '", f.tag,
                                                   "'): ", field, " = ", value,
                                                   " is not accepted; expected ", expected));
  };
  if (f.tag.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("position ", index, ": tag = '' is not accepted; expected a tag id"));
  }
  if (!std::isfinite(f.x_m)) return bad("x_m", f.x_m, "finite metres");
  if (!std::isfinite(f.y_m)) return bad("y_m", f.y_m, "finite metres");
  if (!std::isfinite(f.z_m)) return bad("z_m", f.z_m, "finite metres");
  if (f.anchors_used < 0) return bad("anchors_used", f.anchors_used, ">= 0");
  // Quality can be unknown (NaN) but not infinite or negative.
  if (std::isinf(f.residual_rms_m) || f.residual_rms_m < 0) {
    return bad("residual_rms_m", f.residual_rms_m, ">= 0 or NaN");
  }
  if (std::isinf(f.dop) || f.dop < 0) return bad("dop", f.dop, ">= 0 or NaN");
  for (double sigma : {f.horizontal_sigma_m, f.vertical_sigma_m}) {
    if (std::isinf(sigma) || sigma < 0) return bad("sigma_m", sigma, ">= 0 or NaN");
  }
  auto check_ids = [&](const std::vector<std::string>& ids, const char* what) {
    for (const std::string& a : ids) {
      if (a.empty() || a.find(',') != std::string::npos) {
        return absl::InvalidArgumentError(
            absl::StrCat("position ", index, " (tag '", f.tag, "'): ", what, " '", a,
                         "' is not accepted; expected an id without ','"));
      }
    }
    return absl::OkStatus();
  };
  UWB_RETURN_IF_ERROR(check_ids(f.excluded_anchors, "excluded anchor"));
  if (!f.tracked) return absl::OkStatus();
  const TrackedPosition& t = *f.tracked;
  // Every value of a tracked position is known: the filter always has its state.
  for (const auto& [field, value] : {std::pair{"tracked.x_m", t.x_m},
                                     {"tracked.y_m", t.y_m},
                                     {"tracked.z_m", t.z_m},
                                     {"tracked.vx_mps", t.vx_mps},
                                     {"tracked.vy_mps", t.vy_mps},
                                     {"tracked.vz_mps", t.vz_mps}}) {
    if (!std::isfinite(value)) return bad(field, value, "a finite number");
  }
  for (const auto& [field, value] : {std::pair{"tracked.horizontal_sigma_m", t.horizontal_sigma_m},
                                     {"tracked.vertical_sigma_m", t.vertical_sigma_m}}) {
    if (!(std::isfinite(value) && value >= 0)) return bad(field, value, "finite metres >= 0");
  }
  if (t.ranges_used < 0) return bad("tracked.ranges_used", t.ranges_used, ">= 0");
  return check_ids(t.gated_anchors, "gated anchor");
}

// The tag's key, or nullopt when it never had a fix (or never ranged).
absl::StatusOr<std::optional<int64_t>> TagKey(Connection& db, const std::string& tag) {
  UWB_ASSIGN_OR_RETURN(Statement * stmt, db.Prepare("SELECT key FROM device_keys WHERE id = ?1"));
  stmt->Bind(1, tag);
  UWB_ASSIGN_OR_RETURN(bool row, stmt->Step("look up tag"));
  std::optional<int64_t> key;
  if (row) key = stmt->Int(0);
  stmt->Reset();
  return key;
}

absl::StatusOr<std::optional<PositionFix>> LatestOf(Connection& db, int64_t key,
                                                    const std::string& tag) {
  UWB_ASSIGN_OR_RETURN(
      Statement * stmt,
      db.Prepare(absl::StrCat(kColumns, "WHERE tag = ?1 ORDER BY time_ns DESC, id DESC LIMIT 1")));
  stmt->Bind(1, key);
  UWB_ASSIGN_OR_RETURN(bool row, stmt->Step("read latest position"));
  std::optional<PositionFix> fix;
  if (row) fix = ReadFix(*stmt, tag);
  stmt->Reset();
  return fix;
}

}  // namespace

absl::Status PositionStore::Append(const std::vector<PositionFix>& fixes) {
  for (size_t k = 0; k < fixes.size(); ++k) UWB_RETURN_IF_ERROR(ValidateFix(k, fixes[k]));
  if (fixes.empty()) return absl::OkStatus();
  return context_->writer->Run([&](WriteContext& w) -> absl::Status {
    UWB_ASSIGN_OR_RETURN(
        Statement * stmt,
        w.db.Prepare("INSERT INTO positions (tag, time_ns, x_m, y_m, z_m, anchors_used, "
                     "residual_rms_m, dop, calibration_id, quality, excluded_anchors, "
                     "quality_reasons, horizontal_sigma_m, vertical_sigma_m, tracked_state, "
                     "tracked_x_m, tracked_y_m, tracked_z_m, tracked_vx_mps, tracked_vy_mps, "
                     "tracked_vz_mps, tracked_horizontal_sigma_m, tracked_vertical_sigma_m, "
                     "tracked_ranges_used, tracked_gated_anchors) "
                     "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, "
                     "?16, ?17, ?18, ?19, ?20, ?21, ?22, ?23, ?24, ?25)"));
    for (const PositionFix& f : fixes) {
      UWB_ASSIGN_OR_RETURN(const int32_t tag, w.keys.Device(f.tag));
      stmt->Bind(1, int64_t{tag});
      stmt->Bind(2, f.time_ns);
      stmt->Bind(3, f.x_m);
      stmt->Bind(4, f.y_m);
      stmt->Bind(5, f.z_m);
      stmt->Bind(6, int64_t{f.anchors_used});
      // SQLite binds NaN as NULL: unknown quality reads back as NaN.
      stmt->Bind(7, f.residual_rms_m);
      stmt->Bind(8, f.dop);
      stmt->Bind(9, f.calibration_id);
      stmt->Bind(10, f.quality);
      stmt->Bind(11, absl::StrJoin(f.excluded_anchors, ","));
      stmt->Bind(12, f.quality_reasons);
      stmt->Bind(13, f.horizontal_sigma_m);
      stmt->Bind(14, f.vertical_sigma_m);
      if (f.tracked) {
        const TrackedPosition& t = *f.tracked;
        stmt->Bind(15, std::string(StateName(t.state)));
        int column = 16;
        for (double v : {t.x_m, t.y_m, t.z_m, t.vx_mps, t.vy_mps, t.vz_mps, t.horizontal_sigma_m,
                         t.vertical_sigma_m}) {
          stmt->Bind(column++, v);
        }
        stmt->Bind(24, int64_t{t.ranges_used});
        stmt->Bind(25, absl::StrJoin(t.gated_anchors, ","));
      } else {
        for (int column = 15; column <= 25; ++column) stmt->BindNull(column);
      }
      UWB_RETURN_IF_ERROR(stmt->Run("append position of '" + f.tag + "'"));
    }
    return absl::OkStatus();
  });
}

absl::StatusOr<std::vector<PositionFix>> PositionStore::Track(const std::string& tag,
                                                              int64_t from_ns, int64_t to_ns,
                                                              int64_t limit) {
  return internal::WithReadSnapshot(
      *context_->readers, [&](Connection& db) -> absl::StatusOr<std::vector<PositionFix>> {
        std::vector<PositionFix> track;
        UWB_ASSIGN_OR_RETURN(std::optional<int64_t> key, TagKey(db, tag));
        if (!key || from_ns >= to_ns) return track;
        UWB_ASSIGN_OR_RETURN(
            Statement * stmt,
            db.Prepare(absl::StrCat(kColumns,
                                    "WHERE tag = ?1 AND time_ns >= ?2 AND time_ns < ?3 "
                                    "ORDER BY time_ns, id LIMIT ?4")));
        stmt->Bind(1, *key);
        stmt->Bind(2, from_ns);
        stmt->Bind(3, to_ns);
        stmt->Bind(4, limit > 0 ? limit : int64_t{-1});
        for (;;) {
          UWB_ASSIGN_OR_RETURN(bool row, stmt->Step("read track"));
          if (!row) break;
          track.push_back(ReadFix(*stmt, tag));
        }
        return track;
      });
}

absl::StatusOr<TrackPage> PositionStore::ReadTrackPage(const std::string& tag, int64_t from_ns,
                                                       int64_t to_ns, int64_t limit,
                                                       std::optional<TrackCursor> after) {
  if (limit < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("a track page's limit = ", limit, " is not accepted; expected at least 1"));
  }
  return internal::WithReadSnapshot(
      *context_->readers, [&](Connection& db) -> absl::StatusOr<TrackPage> {
        TrackPage page;
        UWB_ASSIGN_OR_RETURN(std::optional<int64_t> key, TagKey(db, tag));
        if (!key || from_ns >= to_ns) return page;
        // Before the first page the cursor is just before the range.
        const TrackCursor start = after.value_or(TrackCursor{from_ns, -1});
        UWB_ASSIGN_OR_RETURN(
            Statement * stmt,
            db.Prepare(absl::StrCat(kColumns,
                                    "WHERE tag = ?1 AND time_ns >= ?2 AND time_ns < ?3 "
                                    "AND (time_ns > ?5 OR (time_ns = ?5 AND id > ?6)) "
                                    "ORDER BY time_ns, id LIMIT ?4")));
        stmt->Bind(1, *key);
        // The cursor's time as the lower bound too, so the index range starts at the page, not
        // at the window's start (each page would re-scan every earlier one).
        stmt->Bind(2, std::max(from_ns, start.time_ns));
        stmt->Bind(3, to_ns);
        stmt->Bind(4, limit + 1);  // one more than the page: whether another follows
        stmt->Bind(5, start.time_ns);
        stmt->Bind(6, start.row);
        TrackCursor last;
        for (;;) {
          UWB_ASSIGN_OR_RETURN(bool row, stmt->Step("read track page"));
          if (!row) break;
          if (static_cast<int64_t>(page.fixes.size()) == limit) {
            page.next = last;
            break;
          }
          page.fixes.push_back(ReadFix(*stmt, tag));
          last = {page.fixes.back().time_ns, stmt->Int(kIdColumn)};
        }
        return page;
      });
}

absl::StatusOr<PositionFix> PositionStore::Latest(const std::string& tag) {
  UWB_ASSIGN_OR_RETURN(
      std::optional<PositionFix> fix,
      internal::WithReadSnapshot(
          *context_->readers, [&](Connection& db) -> absl::StatusOr<std::optional<PositionFix>> {
            UWB_ASSIGN_OR_RETURN(std::optional<int64_t> key, TagKey(db, tag));
            if (!key) return std::optional<PositionFix>();
            return LatestOf(db, *key, tag);
          }));
  if (!fix) return absl::NotFoundError(absl::StrCat("tag '", tag, "' has no position"));
  return *std::move(fix);
}

absl::StatusOr<std::vector<PositionFix>> PositionStore::LatestAll() {
  return internal::WithReadSnapshot(
      *context_->readers, [&](Connection& db) -> absl::StatusOr<std::vector<PositionFix>> {
        // One index probe per known device (hundreds) instead of a GROUP BY over the history.
        UWB_ASSIGN_OR_RETURN(Statement * keys,
                             db.Prepare("SELECT key, id FROM device_keys ORDER BY id"));
        std::vector<std::pair<int64_t, std::string>> devices;
        for (;;) {
          UWB_ASSIGN_OR_RETURN(bool row, keys->Step("read device keys"));
          if (!row) break;
          devices.emplace_back(keys->Int(0), keys->Text(1));
        }
        std::vector<PositionFix> latest;
        for (const auto& [key, id] : devices) {
          UWB_ASSIGN_OR_RETURN(std::optional<PositionFix> fix, LatestOf(db, key, id));
          if (fix) latest.push_back(*std::move(fix));
        }
        return latest;
      });
}

}  // namespace uwb::storage
