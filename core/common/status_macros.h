#ifndef TOPOMAP_CORE_COMMON_STATUS_MACROS_H_
#define TOPOMAP_CORE_COMMON_STATUS_MACROS_H_

#include "absl/status/status.h"
#include "absl/status/statusor.h"

// Returns from the enclosing function if `expr` (an absl::Status) is not OK.
#define TOPOMAP_RETURN_IF_ERROR(expr)                  \
  do {                                                 \
    const ::absl::Status topomap_status_ = (expr);     \
    if (!topomap_status_.ok()) return topomap_status_; \
  } while (0)

#define TOPOMAP_STATUS_CONCAT_INNER_(a, b) a##b
#define TOPOMAP_STATUS_CONCAT_(a, b) TOPOMAP_STATUS_CONCAT_INNER_(a, b)

// `TOPOMAP_ASSIGN_OR_RETURN(auto x, MakeX());` assigns the value of an
// absl::StatusOr<T> or returns its status from the enclosing function.
#define TOPOMAP_ASSIGN_OR_RETURN(lhs, expr) \
  TOPOMAP_ASSIGN_OR_RETURN_IMPL_(           \
      TOPOMAP_STATUS_CONCAT_(topomap_statusor_, __LINE__), lhs, expr)

#define TOPOMAP_ASSIGN_OR_RETURN_IMPL_(statusor, lhs, expr) \
  auto statusor = (expr);                                   \
  if (!statusor.ok()) return std::move(statusor).status();  \
  lhs = std::move(statusor).value()

#endif  // TOPOMAP_CORE_COMMON_STATUS_MACROS_H_
