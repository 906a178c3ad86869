// UWB_RETURN_IF_ERROR / UWB_ASSIGN_OR_RETURN for every layer (Debian's Abseil has no
// status_macros.h): early returns of an absl::Status, without the hand-written copies.
//   UWB_RETURN_IF_ERROR(store.Write(batch));          // returns the Status unless OK
//   UWB_ASSIGN_OR_RETURN(Device d, fleet.GetDevice(id));  // or returns its Status
#pragma once

#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

#define UWB_STATUS_CONCAT_INNER(a, b) a##b
#define UWB_STATUS_CONCAT(a, b) UWB_STATUS_CONCAT_INNER(a, b)

#define UWB_RETURN_IF_ERROR(expr)                                     \
  do {                                                                \
    if (absl::Status status_ = (expr); !status_.ok()) return status_; \
  } while (0)

#define UWB_ASSIGN_OR_RETURN(lhs, expr) \
  UWB_ASSIGN_OR_RETURN_IMPL(UWB_STATUS_CONCAT(statusor_, __LINE__), lhs, expr)

#define UWB_ASSIGN_OR_RETURN_IMPL(statusor, lhs, expr) \
  auto statusor = (expr);                              \
  if (!statusor.ok()) return statusor.status();        \
  lhs = std::move(*statusor)
