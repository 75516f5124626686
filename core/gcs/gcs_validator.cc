#include "core/gcs/gcs_validator.h"

#include <algorithm>

#include "absl/container/btree_map.h"
#include "absl/strings/str_cat.h"
#include "core/gcs/growing_cell_structures.h"

namespace topomap::gcs {
namespace {

absl::Status Violation(const NodeId& id, absl::string_view what) {
  return absl::FailedPreconditionError(
      absl::StrCat("GCS graph: cell ", id.value(), ": ", what));
}

bool Adjacent(const Node& a, NodeId b) {
  return std::binary_search(a.neighbours.begin(), a.neighbours.end(), b);
}

bool InTriangle(const Node& c,
                const absl::btree_map<NodeId, const Node*>& by_id) {
  const auto& n = c.neighbours;
  for (size_t i = 0; i < n.size(); ++i) {
    const Node& u = *by_id.at(n[i]);
    for (size_t j = i + 1; j < n.size(); ++j) {
      if (Adjacent(u, n[j])) return true;
    }
  }
  return false;
}

}  // namespace

absl::Status ValidateCellGraph(int dimension,
                               const std::vector<const Node*>& nodes) {
  absl::btree_map<NodeId, const Node*> by_id;
  for (const Node* node : nodes) {
    if (node->id.value() < 0) return Violation(node->id, "negative id");
    if (!by_id.emplace(node->id, node).second) {
      return Violation(node->id, "duplicate cell id");
    }
    if (node->prototype.size() != dimension) {
      return Violation(node->id,
                       absl::StrCat("prototype has ", node->prototype.size(),
                                    " values, dimension is ", dimension));
    }
  }
  for (const Node* node : nodes) {
    const auto& n = node->neighbours;
    for (size_t i = 0; i < n.size(); ++i) {
      if (n[i] == node->id) return Violation(node->id, "self-loop");
      if (i > 0 && n[i] == n[i - 1]) {
        return Violation(node->id,
                         absl::StrCat("duplicate edge to ", n[i].value()));
      }
      if (i > 0 && n[i] < n[i - 1]) {
        return Violation(node->id, "neighbour list not ascending");
      }
      const auto it = by_id.find(n[i]);
      if (it == by_id.end()) {
        return Violation(node->id,
                         absl::StrCat("edge to missing cell ", n[i].value()));
      }
      if (!Adjacent(*it->second, node->id)) {
        return Violation(node->id, absl::StrCat("edge to ", n[i].value(),
                                                " is not symmetric"));
      }
    }
  }
  if (nodes.size() >= 3) {
    for (const Node* node : nodes) {
      if (!InTriangle(*node, by_id)) {
        return Violation(node->id, "not part of any triangle");
      }
    }
  }
  return absl::OkStatus();
}

absl::Status ValidateCellGraph(int dimension, const std::vector<Node>& nodes) {
  std::vector<const Node*> pointers;
  pointers.reserve(nodes.size());
  for (const Node& n : nodes) pointers.push_back(&n);
  return ValidateCellGraph(dimension, pointers);
}

absl::Status ValidateGraph(const GrowingCellStructures& gcs) {
  std::vector<const Node*> pointers;
  pointers.reserve(gcs.size());
  gcs.ForEachNode([&](const Node& n) { pointers.push_back(&n); });
  absl::Status status = ValidateCellGraph(gcs.options().dimension, pointers);
  if (!status.ok()) {
    // A live network only reaches a broken graph through a bug.
    return absl::InternalError(status.message());
  }
  return absl::OkStatus();
}

}  // namespace topomap::gcs
