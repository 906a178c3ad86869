// RETURN_IF_ERROR / ASSIGN_OR_RETURN for the storage sources (Debian's Abseil has no
// status_macros.h). Internal to storage/; not a public header.
#pragma once

#include "absl/status/status.h"
#include "absl/status/statusor.h"

#define STORAGE_CONCAT_INNER(a, b) a##b
#define STORAGE_CONCAT(a, b) STORAGE_CONCAT_INNER(a, b)

#define STORAGE_RETURN_IF_ERROR(expr)                                 \
  do {                                                                \
    if (absl::Status status_ = (expr); !status_.ok()) return status_; \
  } while (0)

#define STORAGE_ASSIGN_OR_RETURN(lhs, expr) \
  STORAGE_ASSIGN_OR_RETURN_IMPL(STORAGE_CONCAT(statusor_, __LINE__), lhs, expr)

#define STORAGE_ASSIGN_OR_RETURN_IMPL(statusor, lhs, expr) \
  auto statusor = (expr);                                  \
  if (!statusor.ok()) return statusor.status();            \
  lhs = std::move(*statusor)
